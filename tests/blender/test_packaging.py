"""The extension zip: build, validate, install into an isolated user folder, run from there."""

import json
import os
import subprocess
import sys
import zipfile

import build_addon

HERE = os.path.dirname(os.path.abspath(__file__))


def test_built_extension_installs_and_runs(tmp_path, bundled_probe):
    zip_path = build_addon.build(str(tmp_path / "dist"))  # validates with blender_ext.py too
    with zipfile.ZipFile(zip_path) as archive:
        shipped = archive.namelist()
    assert {name.split("/")[0] for name in shipped} == {"__init__.py", "blender_manifest.toml", "core", "blender",
                                                        "wheels"}  # what Blender runs, and nothing else
    assert not any(name.endswith((".pyc", "/")) or "__pycache__" in name for name in shipped)
    sources = {os.path.relpath(os.path.join(folder, name), build_addon.SOURCE).replace(os.sep, "/")
               for part in ("core", "blender") for folder, _, names in os.walk(os.path.join(build_addon.SOURCE, part))
               for name in names if name.endswith(".py")}
    assert sources <= set(shipped)  # every module of the add-on's two packages is there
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
