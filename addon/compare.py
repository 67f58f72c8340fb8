"""Compare world-HDRI lighting with median-cut lamp constellations by rendering; see --help.

Inside Blender:  blender --background blend_scenes/course_scene.blend --python addon/compare.py -- [options]
With bpy:        python addon/compare.py --scene blend_scenes/course_scene.blend [options]
One render:      python addon/compare.py render --scene … --hdri … --method lamps --count 16 --samples 16 --out DIR

Only start-up lives here (finding the repository, telling the two ways apart, registering the
add-on from the source tree); the work is in addon/comparison/.
"""

import os
import signal
import sys

INSIDE_BLENDER = "bpy" in sys.modules  # Blender imports bpy before it runs a --python script
REPO_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    if REPO_ROOT not in sys.path:
        sys.path.insert(0, REPO_ROOT)
    from addon.comparison.options import parse_options, script_arguments

    arguments = script_arguments(inside_blender=INSIDE_BLENDER)
    if arguments[:1] == ["render"]:
        return render_one(arguments[1:])
    import bpy

    # Blender swallows Ctrl+C, and Python could only act on it after the render in progress.
    # Stop at once instead: every file is written whole or not at all, so the next run resumes.
    signal.signal(signal.SIGINT, signal.SIG_DFL)

    probes = bpy.utils.system_resource("DATAFILES", path=os.path.join("studiolights", "world"))
    options = parse_options(arguments, default_probe_folder=probes or None, default_scene=bpy.data.filepath or None)

    import addon
    from addon.cluster import ClusterError
    from addon.comparison.runner import run
    from addon.ledger import LedgerError

    addon.register()
    try:
        return run(options)
    except (LedgerError, ClusterError) as error:
        print(f"compare: error: {error}", file=sys.stderr)
        return 2
    finally:
        addon.unregister()  # the bpy 4.2 module crashes at exit while add-on classes are registered


def render_one(arguments):
    """``compare.py render …``: one variant into a folder, as a farm manager's plain command."""
    import addon
    from addon.comparison import render_step

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    addon.register()
    try:
        return render_step.main(arguments)
    finally:
        addon.unregister()


if __name__ == "__main__":
    try:
        status = main()
    except SystemExit as stop:  # argparse's --help or a refused option
        status = stop.code or 0
    sys.stdout.flush()
    sys.stderr.flush()
    if INSIDE_BLENDER:
        # Blender reports a script's SystemExit as an error and goes on; os._exit hands the status to the shell
        os._exit(status)
    sys.exit(status)
