"""One render of a comparison on its own: the ``compare.py render`` command, and the render process
that each Dask worker keeps.

The command renders one variant, described by its options, into a folder laid out as --out is
(``renders/<label>/<stem>.exr``, the lamps' light list beside it) and writes its results.json entry
as ``<stem>.entry.json``: a farm manager (Flamenco) can run each variant as a plain command.

bpy cannot be used from a Dask worker's task threads (opening a .blend there crashes Blender), so
each worker drives one child process that imports bpy once and renders the jobs it is sent, one
at a time, in its main thread (``serve``). The child quits when its worker goes, even mid-render.
"""

import json
import os
import pickle
import shutil
import signal
import struct
import sys
import tempfile
import threading
import time

from ..core.light_list import write_json_atomically
from .options import (ENGINES, HORIZON_SPLITS, LAMP_METHODS, MATERIALS, REFLECTIONS, SHADOW_SOFTNESS, OneLineParser,
                      angle_scale, engine_name, percent, positive_int)

METHODS = ("reference", "world", "lamps")
LENGTH = struct.Struct("<Q")


def build_parser():
    parser = OneLineParser(
        prog="compare render",
        description="Render one variant of a comparison into --out, laid out as compare.py's --out: the linear EXR "
                    "under renders/<label>/, the lamps' light list beside it, and the results.json entry as "
                    "<stem>.entry.json. For farm managers that run one plain command per render.",
        epilog="Example: python addon/compare.py render --hdri forest.exr --method lamps --count 16 --samples 16 "
               "--out out/one")
    parser.add_argument("--scene", required=True, metavar="BLEND", help="the scene to render")
    parser.add_argument("--hdri", required=True, metavar="PATH", help="the probe (EXR or Radiance .hdr)")
    parser.add_argument("--engine", type=engine_name, default="CYCLES", help=f"one of {', '.join(ENGINES)}")
    parser.add_argument("--method", choices=METHODS, required=True,
                        help="reference or world (lit by the HDRI) or lamps (by a constellation)")
    parser.add_argument("--samples", type=positive_int, required=True, metavar="SPP")
    parser.add_argument("--count", type=positive_int, metavar="N", help="lamps: how many")
    parser.add_argument("--split", choices=LAMP_METHODS, default="median-cut", help="lamps: how the probe is split")
    parser.add_argument("--horizon-split", choices=HORIZON_SPLITS, default="no", help="lamps: cut at the horizon first")
    parser.add_argument("--shadow-softness", choices=SHADOW_SOFTNESS, type=str.upper, default="HARD",
                        help="lamps: HARD, REGION or SPREAD")
    parser.add_argument("--angle-scale", type=angle_scale, help="REGION and SPREAD lamps: the factor on each angle "
                                                                "(default 1)")
    parser.add_argument("--reflections", choices=REFLECTIONS, default="world", help="lamps: what glossy rays see")
    parser.add_argument("--rotation", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"))
    parser.add_argument("--materials", choices=MATERIALS, default="scene")
    parser.add_argument("--resolution-percent", type=percent, default=50, metavar="P")
    parser.add_argument("--threads", type=int, default=0, help="render threads (default 0: the scene's setting)")
    parser.add_argument("--label", help="the folder under renders/ (default: the probe's folder and name)")
    parser.add_argument("--out", required=True, metavar="DIR")
    return parser


def parse_render(argv):
    """(Variant, options, label) of a ``compare.py render`` command line; one line and exit 2 when wrong."""
    from .runner import Variant, probe_labels

    parser = build_parser()
    arguments = parser.parse_args(argv)
    lamps = arguments.method == "lamps"
    if lamps and arguments.count is None:
        parser.error("--count: lamps need a count")
    if arguments.angle_scale is not None and arguments.shadow_softness == "HARD":
        parser.error("--angle-scale: only REGION and SPREAD shadows have an angle to scale")
    if arguments.method == "reference" and arguments.engine != "CYCLES":
        parser.error("--engine: the reference is always a Cycles render")
    for name in ("hdri", "scene"):
        setattr(arguments, name, os.path.abspath(getattr(arguments, name)))
        if not os.path.isfile(getattr(arguments, name)):
            parser.error(f"--{name}: no such file: {getattr(arguments, name)}")
    soft = arguments.shadow_softness != "HARD"
    variant = Variant(arguments.hdri, arguments.engine, arguments.method, arguments.count if lamps else None,
                      arguments.samples, arguments.split if lamps else None,
                      HORIZON_SPLITS[arguments.horizon_split] if lamps else None,
                      arguments.shadow_softness if lamps else None,
                      (arguments.angle_scale or 1.0) if lamps and soft else None,
                      arguments.reflections if lamps else None)
    label = arguments.label or probe_labels([arguments.hdri])[arguments.hdri]
    return variant, arguments, label


def main(argv, stream=sys.stderr):
    """``compare.py render …``: 0 when the render was made, 1 when it failed (recorded in its entry)."""
    import bpy

    from . import scene as blender_scene
    from .runner import attempt_render, new_entry, output_stem

    variant, options, label = parse_render(argv)
    fields, failure = attempt_render(variant, options, options.out, label, options.threads)
    entry = new_entry(variant, blender_scene.render_resolution(bpy.context.scene))
    entry.update(fields, error=failure)
    path = os.path.join(options.out, output_stem(variant, label) + ".entry.json")
    write_json_atomically(path, entry)
    print(f"{variant.describe(os.path.basename(variant.probe))}: "
          + (f"FAILED: {failure}" if failure else f"{entry['render_seconds']:.1f} s") + f" -> {path}",
          file=stream)
    return 1 if failure else 0


def send(stream, message):
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(LENGTH.pack(len(data)) + data)
    stream.flush()


def receive(stream):
    """The next message, or EOFError when the other side has gone."""
    header = stream.read(LENGTH.size)
    if len(header) < LENGTH.size:
        raise EOFError
    (length,) = LENGTH.unpack(header)
    data = stream.read(length)
    if len(data) < length:
        raise EOFError
    return pickle.loads(data)


def render_job(job):
    """One variant rendered in a temporary folder: its entry's fields, why it failed (or None), the EXR's
    bytes and the lamps' light list, with the input files' local paths put back to the client's paths."""
    from types import SimpleNamespace

    from .runner import Variant, attempt_render

    folder = tempfile.mkdtemp(prefix="median-cut-lights-render-")
    variant = Variant(**job["variant"])
    try:
        options = SimpleNamespace(scene=job["scene"], rotation=job["rotation"], materials=job["materials"],
                                  resolution_percent=job["resolution_percent"])
        start = time.perf_counter()
        fields, failure = attempt_render(variant, options, folder, job["label"], job["threads"])
        seconds = time.perf_counter() - start
        exr = lights = None
        if failure is None:
            with open(os.path.join(folder, fields["exr"]), "rb") as stream:
                exr = stream.read()
            if fields.get("lights"):
                with open(os.path.join(folder, fields["lights"]), encoding="utf-8") as stream:
                    lights = json.load(stream)
                if lights["source"]["path"] == variant.probe:
                    lights["source"]["path"] = job["probe"]
        else:
            failure = failure.replace(variant.probe, job["probe"])
        return {"fields": fields, "failure": failure, "exr": exr, "lights": lights, "seconds": seconds}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def quit_when_orphaned(parent):
    """End this process at once when its parent (the worker) is gone, even mid-render."""
    while True:
        if os.getppid() != parent:
            os._exit(3)
        time.sleep(0.5)


def serve():
    """The worker's render process: jobs in on stdin, results out on what was stdout; Blender's own log
    goes to stderr, which the worker points at its stdout (where a sequential run's log goes)."""
    replies = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    threading.Thread(target=quit_when_orphaned, args=(os.getppid(),), daemon=True).start()
    import bpy

    import addon

    addon.register()
    send(replies, {"blender": bpy.app.version_string})
    while True:
        try:
            job = receive(sys.stdin.buffer)
        except EOFError:
            break
        send(replies, render_job(job))
    addon.unregister()  # the bpy 4.2 module crashes at exit while add-on classes are registered
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    if sys.argv[1:] != ["--serve"]:
        sys.exit("usage: python -m addon.comparison.render_step --serve (a Dask worker starts it; to render one "
                 "variant use: python addon/compare.py render --help)")
    serve()
