import os
import subprocess
import sys

import pytest

from tests.conftest import REPO, shared_probe_path

COMPARE = os.path.join(REPO, "addon", "compare.py")
SCENE = os.path.join(REPO, "blend_scenes", "course_scene.blend")


# What Blender's own Python lacks of what the comparison can use (OpenEXR brings Imath, usd-core pxr)
BLENDERS_PYTHON_LACKS = ("OpenEXR", "Imath", "OpenImageIO", "pxr", "dask", "distributed", "flip_evaluator", "tqdm")
WITHOUT = """
import runpy, sys

class Without:
    \"\"\"One of Python's finders, finding nothing of the packages left out.\"\"\"

    def __init__(self, finder):
        self.finder = finder

    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in {packages!r}:
            return None
        return self.finder.find_spec(name, path, target)

    def __getattr__(self, name):
        return getattr(self.finder, name)

sys.meta_path[:] = [Without(finder) for finder in sys.meta_path]
sys.argv = [{script!r}] + {arguments!r}
runpy.run_path({script!r}, run_name="__main__")
"""


def run_compare(*arguments, timeout=240):
    """Run addon/compare.py with the bpy module of this interpreter; the CompletedProcess."""
    return subprocess.run([sys.executable, COMPARE, *map(str, arguments)], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


def run_without(packages, script, *arguments, timeout=240):
    """Run ``script`` as in a Python without ``packages`` (top-level names): importing one fails as where it
    is not installed, and importlib.util.find_spec finds none of them; the CompletedProcess."""
    code = WITHOUT.format(packages=set(packages), script=str(script), arguments=list(map(str, arguments)))
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout, cwd=REPO)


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
