#!/usr/bin/env python3
"""Build the Median Cut Lights extension zip for Blender 4.2 and later, without Blender.

    python build_addon.py [--output-dir dist] [--no-wheels]

Steps: download the OpenEXR wheels (the installed OpenEXR version) for Python 3.11
(Blender 4.2-5.0) and 3.13 (Blender 5.1+) on linux-x64, windows-x64, macos-arm64 and
macos-x64 into addon/wheels/ (a git-ignored cache, reused when present); copy addon/ to
build/extension/ with a manifest that lists those wheels; build the zip there with Blender's
own blender_ext.py (shipped inside the bpy wheel, run under this Python), which keeps only
__init__.py, core/ and blender/ (the manifest's paths_exclude_pattern: the commands and
comparisons run from the repository), and validate the result. Prints the path of the zip.
"""

import argparse
import glob
import importlib.metadata
import importlib.util
import os
import shutil
import subprocess
import sys
import tomllib

REPO = os.path.dirname(os.path.abspath(__file__))
SOURCE = os.path.join(REPO, "addon")
WHEEL_CACHE = os.path.join(SOURCE, "wheels")
STAGING = os.path.join(REPO, "build", "extension")
PYTHON_VERSIONS = ("3.11", "3.13")  # Blender 4.2-5.0, Blender 5.1+
PLATFORM_TAGS = {  # pip --platform tags for each Blender platform, newest first
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64"],
    "macos-x64": ["macosx_10_15_x86_64", "macosx_10_9_x86_64"],
}
STAGING_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", ".*", "wheels")  # wheels: copied as listed


def blender_ext_script():
    """blender_ext.py from the bpy wheel of this Python (found without importing bpy)."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        sys.exit("build_addon.py needs the bpy wheel in this Python (it carries Blender's blender_ext.py)")
    pattern = os.path.join(spec.submodule_search_locations[0], "*", "scripts", "addons_core", "bl_pkg", "cli",
                           "blender_ext.py")
    found = sorted(glob.glob(pattern))
    if not found:
        sys.exit(f"no blender_ext.py under {pattern}")
    return found[-1]


def download_wheels(version):
    """Wheels of OpenEXR ``version`` for every platform and Python, cached in addon/wheels/."""
    os.makedirs(WHEEL_CACHE, exist_ok=True)
    wheels = []
    for platform, tags in PLATFORM_TAGS.items():
        for python in PYTHON_VERSIONS:
            abi = "cp" + python.replace(".", "")
            cached = [path for tag in tags
                      for path in glob.glob(os.path.join(WHEEL_CACHE, f"openexr-{version}-{abi}-{abi}-{tag}.whl"))]
            if not cached:
                command = [sys.executable, "-m", "pip", "download", "--quiet", "--no-deps", "--only-binary=:all:",
                           "--python-version", python, "--dest", WHEEL_CACHE, f"OpenEXR=={version}"]
                for tag in tags:
                    command += ["--platform", tag]
                subprocess.run(command, check=True)
                cached = [path for tag in tags
                          for path in glob.glob(os.path.join(WHEEL_CACHE, f"openexr-{version}-{abi}-{abi}-{tag}.whl"))]
            if not cached:
                sys.exit(f"pip found no OpenEXR {version} wheel for {platform}, Python {python}")
            wheels.append(cached[0])
    return wheels


def stage(wheels):
    """Copy addon/ to build/extension/ with ``wheels`` in wheels/ and listed in its manifest."""
    shutil.rmtree(STAGING, ignore_errors=True)
    shutil.copytree(SOURCE, STAGING, ignore=STAGING_IGNORE)
    if not wheels:
        return
    os.makedirs(os.path.join(STAGING, "wheels"))
    for wheel in wheels:
        shutil.copy2(wheel, os.path.join(STAGING, "wheels"))
    manifest_path = os.path.join(STAGING, "blender_manifest.toml")
    with open(manifest_path, encoding="utf-8") as stream:
        lines = stream.read().splitlines(keepends=True)
    first_table = next(i for i, line in enumerate(lines) if line.startswith("["))  # top-level keys go before it
    lines.insert(first_table, "wheels = [\n" + "".join(f'  "./wheels/{os.path.basename(w)}",\n' for w in wheels)
                 + "]\n\n")
    with open(manifest_path, "w", encoding="utf-8") as stream:
        stream.writelines(lines)


def run_blender_ext(*arguments):
    subprocess.run([sys.executable, blender_ext_script(), *arguments], check=True)


def build(output_dir, with_wheels=True):
    """Build and validate the extension zip in ``output_dir``; returns its path."""
    wheels = download_wheels(importlib.metadata.version("OpenEXR")) if with_wheels else []
    stage(wheels)
    os.makedirs(output_dir, exist_ok=True)
    with open(os.path.join(STAGING, "blender_manifest.toml"), "rb") as stream:
        manifest = tomllib.load(stream)
    zip_path = os.path.join(os.path.abspath(output_dir), f"{manifest['id']}-{manifest['version']}.zip")
    run_blender_ext("build", "--source-dir", STAGING, "--output-filepath", zip_path)
    run_blender_ext("validate", zip_path)
    return zip_path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output-dir", default=os.path.join(REPO, "dist"), help="where the zip goes (default: dist/)")
    parser.add_argument("--no-wheels", action="store_true",
                        help="leave OpenEXR out: smaller and offline, the add-on then reads images via image.pixels")
    arguments = parser.parse_args(argv)
    print(build(arguments.output_dir, with_wheels=not arguments.no_wheels))


if __name__ == "__main__":
    main()
