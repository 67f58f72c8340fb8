"""One render of a comparison: a variant from a fresh load of the scene to its EXR and light list.

The runner renders each variant this way, so does a cluster worker's render process
(render_process.py), and so does the ``compare.py render`` command: it renders one variant,
described by its options, into a folder laid out as --out is (``renders/<label>/<stem>.exr``,
the lamps' light list beside it) and writes its results.json entry as ``<stem>.entry.json``, so
that a farm manager (Flamenco) can run each variant as a plain command.
"""

import json
import os
import shutil
import sys
import tempfile
import time

import bpy

from ..arguments import OneLineParser, angle_scale, choice_of, finite_number, percent, positive_int
from ..blender import scene_render
from ..core.light_list import write_json_atomically
from .model import (DIFFUSE_ALBEDO, ENGINES, HORIZON_SPLITS, LAMP_METHODS, MATERIALS, REFLECTIONS, RENDER_METHODS,
                    SHADOWS, RenderSettings, Variant, new_entry, output_stem, probe_file, probe_labels,
                    with_probe_file, world_in_blend)


def build_parser():
    parser = OneLineParser(
        prog="compare render",
        description="Render one variant of a comparison into --out, laid out as compare.py's --out: the linear EXR "
                    "under renders/<label>/, the lamps' light list beside it, and the results.json entry as "
                    "<stem>.entry.json. For farm managers that run one plain command per render.",
        epilog="Example: python addon/compare.py render --hdri forest.exr --method lamps --count 16 --samples 16 "
               "--out out/one")
    parser.add_argument("--scene", required=True, metavar="BLEND", help="the scene to render")
    parser.add_argument("--hdri", required=True, metavar="PATH",
                        help="the probe: an image (EXR, Radiance .hdr) or a world of a .blend, FILE.blend:WORLD")
    parser.add_argument("--engine", type=choice_of(ENGINES, "engine"), default="CYCLES",
                        help=f"one of {', '.join(ENGINES)}")
    parser.add_argument("--method", choices=RENDER_METHODS, required=True,
                        help="reference or world (lit by the HDRI) or lamps (by a constellation)")
    parser.add_argument("--samples", type=positive_int, required=True, metavar="SPP")
    parser.add_argument("--count", type=positive_int, metavar="N", help="lamps: how many")
    parser.add_argument("--split", choices=LAMP_METHODS, default="median-cut", help="lamps: how the probe is split")
    parser.add_argument("--horizon-split", choices=HORIZON_SPLITS, default="no", help="lamps: cut at the horizon first")
    parser.add_argument("--shadow-softness", type=choice_of(SHADOWS, "shadow rule"), default="hard",
                        help=f"lamps: {', '.join(SHADOWS)}")
    parser.add_argument("--angle-scale", type=angle_scale, help="region and spread lamps: the factor on each angle "
                                                                "(default 1)")
    parser.add_argument("--reflections", choices=REFLECTIONS, default="world", help="lamps: what glossy rays see")
    parser.add_argument("--rotation", nargs=3, type=finite_number, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "Z"))
    parser.add_argument("--materials", choices=MATERIALS, default="scene")
    parser.add_argument("--resolution-percent", type=percent, default=50, metavar="P")
    parser.add_argument("--threads", type=int, default=0, help="render threads (default 0: the scene's setting)")
    parser.add_argument("--label", help="the folder under renders/ (default: the probe's folder and name)")
    parser.add_argument("--out", required=True, metavar="DIR")
    return parser


def parse_render(argv):
    """(Variant, RenderSettings, options, label) of a ``compare.py render`` command line; one line and
    exit 2 when wrong."""
    parser = build_parser()
    arguments = parser.parse_args(argv)
    lamps = arguments.method == "lamps"
    if lamps and arguments.count is None:
        parser.error("--count: lamps need a count")
    if arguments.angle_scale is not None and arguments.shadow_softness == "hard":
        parser.error("--angle-scale: only region and spread shadows have an angle to scale")
    if arguments.method == "reference" and arguments.engine != "CYCLES":
        parser.error("--engine: the reference is always a Cycles render")
    arguments.hdri = with_probe_file(arguments.hdri, os.path.abspath(probe_file(arguments.hdri)))
    arguments.scene = os.path.abspath(arguments.scene)
    for name, path in (("hdri", probe_file(arguments.hdri)), ("scene", arguments.scene)):
        if not os.path.isfile(path):
            parser.error(f"--{name}: no such file: {path}")
    soft = arguments.shadow_softness != "hard"
    variant = Variant(arguments.hdri, arguments.engine, arguments.method, arguments.count if lamps else None,
                      arguments.samples, arguments.split if lamps else None,
                      HORIZON_SPLITS[arguments.horizon_split] if lamps else None,
                      arguments.shadow_softness if lamps else None,
                      (arguments.angle_scale or 1.0) if lamps and soft else None,
                      arguments.reflections if lamps else None)
    label = arguments.label or probe_labels([arguments.hdri])[arguments.hdri]
    settings = RenderSettings(arguments.scene, tuple(arguments.rotation), arguments.materials,
                              arguments.resolution_percent)
    return variant, settings, arguments, label


def main(argv, stream=sys.stderr):
    """``compare.py render …``: 0 when the render was made, 1 when it failed (recorded in its entry)."""
    variant, settings, options, label = parse_render(argv)
    fields, failure = attempt_render(variant, settings, options.out, label, options.threads)
    entry = new_entry(variant, scene_render.render_resolution(bpy.context.scene))
    entry.update(fields, error=failure)
    path = os.path.join(options.out, output_stem(variant, label) + ".entry.json")
    write_json_atomically(path, entry)
    print(f"{variant.describe(os.path.basename(variant.probe))}: "
          + (f"FAILED: {failure}" if failure else f"{entry['render_seconds']:.1f} s") + f" -> {path}",
          file=stream)
    return 1 if failure else 0


def render_variant(variant, settings, out, label, threads=0):
    """Render one variant from a fresh load of the scene into renders/``label``/; its results.json
    entry (without metrics). ``threads``: the render threads, 0 for the scene's own setting."""
    scene = scene_render.open_scene(settings.scene)
    scene_render.put_probe(scene, world_in_blend(variant.probe) or variant.probe, settings.rotation)
    if settings.materials == "diffuse":
        scene_render.make_materials_diffuse(scene, DIFFUSE_ALBEDO)
    scene_render.configure_render(scene, variant.engine, variant.samples, settings.resolution_percent, variant.seed,
                                  threads)
    stem = output_stem(variant, label)
    os.makedirs(os.path.dirname(os.path.join(out, stem)), exist_ok=True)  # the lamps' list comes before the EXR
    entry = {"seed": variant.seed, "error": None}
    if variant.method == "lamps":
        seconds, document = scene_render.add_lamps(scene, variant.count, variant.split, variant.horizon_split,
                                                   variant.shadow_softness, variant.angle_scale,
                                                   keep_glossy=variant.reflections == "world")
        entry.update(setup_seconds=round(seconds, 3), lights=stem + ".json")
        write_json_atomically(os.path.join(out, entry["lights"]), document)
    entry["engine_settings"] = scene_render.engine_settings(scene)
    seconds = scene_render.render_exr(scene, os.path.join(out, stem + ".exr"))
    entry.update(render_seconds=round(seconds, 3), exr=stem + ".exr")
    return entry


def attempt_render(variant, settings, out, label, threads=0):
    """render_variant's fields and None, or no fields and why it failed: a failed variant must not cost
    the others."""
    try:
        return render_variant(variant, settings, out, label, threads), None
    except scene_render.RenderFailure as error:
        return {}, str(error)
    except Exception as error:
        return {}, f"{type(error).__name__}: {error}"


def render_job(job):
    """One variant rendered in a temporary folder: its entry's fields, why it failed (or None), the EXR's
    bytes and the lamps' light list, with the input files' local paths put back to the client's paths."""
    folder = tempfile.mkdtemp(prefix="median-cut-lights-render-")
    variant = job["variant"]
    try:
        start = time.perf_counter()
        fields, failure = attempt_render(variant, job["settings"], folder, job["label"], job["threads"])
        seconds = time.perf_counter() - start
        exr = lights = None
        if failure is None:
            with open(os.path.join(folder, fields["exr"]), "rb") as stream:
                exr = stream.read()
            if fields.get("lights"):
                with open(os.path.join(folder, fields["lights"]), encoding="utf-8") as stream:
                    lights = json.load(stream)
                if lights["source"]["path"] == probe_file(variant.probe):
                    lights["source"]["path"] = probe_file(job["probe"])
        else:
            failure = failure.replace(probe_file(variant.probe), probe_file(job["probe"]))
        return {"fields": fields, "failure": failure, "exr": exr, "lights": lights, "seconds": seconds}
    finally:
        shutil.rmtree(folder, ignore_errors=True)
