"""Reading our USD and glTF light lists back with independent tools, for the core and add-on tests:
pxr for USD, the Khronos glTF validator (Node) for glTF."""

import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from tests.conftest import REPO

VALIDATOR_SCRIPT = os.path.join(REPO, "tests", "gltf_validator.js")
VALIDATOR_MODULES = os.path.join(REPO, ".gltf-validator", "node_modules")


def gltf_validator_reports(*paths):
    """The Khronos validator's report of each file. Skips where Node or the validator is missing,
    except on CI (CI=true), where setup.sh installs them and a missing one is a failure."""
    node = shutil.which("node")
    missing = ("Node is not installed" if node is None else
               None if os.path.isdir(os.path.join(VALIDATOR_MODULES, "gltf-validator")) else
               f"gltf-validator is not installed in {VALIDATOR_MODULES} (./setup.sh installs it with npm)")
    if missing:
        (pytest.fail if os.environ.get("CI") else pytest.skip)(f"cannot run the Khronos glTF validator: {missing}")
    result = subprocess.run([node, VALIDATOR_SCRIPT, *map(str, paths)], capture_output=True, text=True,
                            timeout=120, env={**os.environ, "NODE_PATH": VALIDATOR_MODULES})
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def issue_codes(report):
    return [(message["code"], message["pointer"]) for message in report["issues"]["messages"]]


def usd_lights(path):
    """(prim, intensity, color, angle in degrees, direction the light comes from) of every light in a
    USD file, read with pxr: the direction is minus the light's world -Z axis."""
    from pxr import Gf, Usd, UsdGeom, UsdLux

    stage = Usd.Stage.Open(str(path))
    lights = []
    for prim in stage.Traverse():
        if not prim.IsA(UsdLux.DistantLight):
            continue
        light = UsdLux.DistantLight(prim)
        to_world = UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(Usd.TimeCode.Default())
        direction = -np.array(to_world.TransformDir(Gf.Vec3d(0, 0, -1)))
        lights.append((prim, light.GetIntensityAttr().Get(), np.array(light.GetColorAttr().Get()),
                       light.GetAngleAttr().Get(), direction / np.linalg.norm(direction)))
    return stage, lights
