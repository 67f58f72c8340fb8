"""The extension zip: build, validate, install into an isolated user folder, run from there."""

import json
import os
import subprocess
import sys

import build_addon

HERE = os.path.dirname(os.path.abspath(__file__))


def test_built_extension_installs_and_runs(tmp_path, bundled_probe):
    zip_path = build_addon.build(str(tmp_path / "dist"))  # validates with blender_ext.py too
    user = tmp_path / "blender_user"
    environment = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    completed = subprocess.run(
        [sys.executable, os.path.join(HERE, "installed_addon_check.py"), zip_path, bundled_probe("forest.exr")],
        env=environment, capture_output=True, text=True, timeout=300, check=True)
    report = json.loads(completed.stdout.strip().splitlines()[-1])
    assert report["enabled"], completed.stdout + completed.stderr
    assert report["module_file"].startswith(str(user))  # the installed copy, not the source tree
    assert report["operator_module"].startswith("bl_ext.user_default.median_cut_lights")
    assert report["result"] == ["FINISHED"] and report["lamps"] == 16
    assert report["exports"] == {"lights.gltf": ["FINISHED"], "lights.usda": ["FINISHED"]}
    assert report["wheel_folders"], "the OpenEXR wheel was not installed with the extension"
