import os
import subprocess
import sys

import pytest

from tests.conftest import REPO, shared_probe_path

COMPARE = os.path.join(REPO, "addon", "compare.py")
SCENE = os.path.join(REPO, "blend_scenes", "course_scene.blend")


def run_compare(*arguments, timeout=240):
    """Run addon/compare.py with the bpy module of this interpreter; the CompletedProcess."""
    return subprocess.run([sys.executable, COMPARE, *map(str, arguments)], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


@pytest.fixture(scope="session")
def small_probes():
    """A 256x128 shared probe and one of the HDRIs bundled with Blender.

    Uffizi rather than Grace: Grace's pin-point lights (10^4 times its mean) put fireflies on the
    chrome ball at test resolutions, and their noise hides the error trend the tests check.
    """
    bpy = pytest.importorskip("bpy")
    shared = shared_probe_path("probulator/uffizi.hdr")
    if shared is None:
        pytest.skip("probulator/uffizi.hdr not available")
    bundled = os.path.join(bpy.utils.system_resource("DATAFILES", path="studiolights/world"), "forest.exr")
    return [shared, bundled]
