"""``python -m addon extract PROBE -n 64 -o lights.json``: the lights of one probe (or of several lit together).

Runs the core in plain Python, without Blender. Every failure is one line on stderr and a
non-zero exit, and no output file is left half-written.
"""

import dataclasses
import glob
import importlib.util
import os
import sys

from .arguments import OneLineParser, finite_number, non_negative_number, positive_number
from .core.extract import METHODS
from .core.light_formats import FORMATS, chosen_format, write_light_list
from .core.lights import SUN_ANGLE_RULES
from .core.output_file import require_writable
from .core.overlay import overlay_png_pixels
from .core.pipeline import ExtractionOptions, probe_file_lights
from .core.png import write_png
from .core.probe import ProbeError

PROG = "python -m addon extract"
HELP = "split a probe into N lights and write them as light-list JSON, USD or glTF"
BUNDLED_PREFIX = "bundled:"
DEFAULT_SUN_ANGLE = "region"


def build_parser(prog=PROG):
    parser = OneLineParser(
        prog=prog,
        description="Split a lat-long probe into N equal-energy regions (Debevec's median cut) and write "
                    "one light per region as light-list JSON (docs/light-list-format.md), USD or glTF 2.0. "
                    "Several probes are lit together, as Add/Mix Shaders of their Backgrounds would: their "
                    "weighted sum is split.",
        epilog="Directions are Blender world space (Z up, image centre along +X); rgb and strength are "
               "a Blender sun's irradiance in W/m^2. The irradiance error printed and stored in the JSON "
               "compares the lights' diffuse irradiance with the probe's over 1000 normals (luminance, "
               "relative to the probe's mean irradiance). Example: python -m addon extract bundled:forest "
               "-n 64 -o lights.json --overlay regions.png; two probes: python -m addon extract sky.exr "
               "sun.hdr --weights 0.7 0.3 -n 64 -o lights.json")
    parser.add_argument("probes", nargs="+", metavar="PROBE",
                        help="an OpenEXR (.exr) or Radiance (.hdr) lat-long image, or bundled:NAME for an "
                             "HDRI shipped with Blender (forest, city, courtyard, interior, night, studio, "
                             "sunrise, sunset); several are summed with --weights, each bilinearly resampled "
                             "to the largest one's size where sizes differ")
    parser.add_argument("-n", "--count", type=int, default=64,
                        help="number of lights, any integer from 1 to the pixel count (default 64)")
    parser.add_argument("-o", "--output", required=True,
                        help="the file to write; its suffix picks the format: .json (light-list JSON), .usda, "
                             ".usd or .usdc (USD, needs usd-core), .gltf or .glb (glTF 2.0); any other is JSON")
    parser.add_argument("--format", choices=sorted(FORMATS), help="write this format whatever the output's suffix")
    parser.add_argument("--overlay", metavar="PNG", help="also write the probe with every region and centroid drawn")
    parser.add_argument("--weights", type=positive_number, nargs="+", metavar="W",
                        help="one positive weight per PROBE, as a Mix Shader's factors or Add Shader's "
                             "sum (default 1 each: the probes added)")
    add_extraction_options(parser)
    return parser


def add_extraction_options(parser):
    """How a probe is split into lights: the options extract and extract-many share."""
    methods = "; ".join(f"{name} ({method.description})" for name, method in METHODS.items())
    parser.add_argument("--method", choices=METHODS, default="median-cut",
                        help=f"how the probe is cut into one region per light: {methods}; default median-cut")
    parser.add_argument("--rotation", type=finite_number, nargs=3, default=(0.0, 0.0, 0.0),
                        metavar=("DEG_X", "DEG_Y", "DEG_Z"),
                        help="a Mapping node's XYZ Euler rotation of the Environment Texture, in degrees "
                             "(one rotation for all probes)")
    parser.add_argument("--strength", type=positive_number, default=1.0,
                        help="the world's Background strength, a positive number (default 1)")
    parser.add_argument("--horizon-split", action="store_true",
                        help="cut along the world's horizon first, so that no light stands for sky and ground at "
                             "once (needs a --rotation about Z only; otherwise a warning and no split)")
    parser.add_argument("--sun-angle", choices=SUN_ANGLE_RULES, default=DEFAULT_SUN_ANGLE,
                        help="each light's sun_angle (its angular diameter, for soft shadows): hard (0), region "
                             "(the cone of its region's solid angle) or spread (the cone its energy is spread "
                             f"over); default {DEFAULT_SUN_ANGLE}")
    parser.add_argument("--angle-scale", type=non_negative_number, default=1.0,
                        help="factor on every sun_angle (default 1)")
    parser.add_argument("--force-aspect", action="store_true", help="accept an image that is not 2:1")


def bundled_probe(name):
    """Path of one of the HDRIs shipped inside the bpy module (studiolights/world/NAME.exr),
    found without importing bpy, so the command starts fast."""
    spec = importlib.util.find_spec("bpy")
    folders = list(spec.submodule_search_locations or []) if spec else []
    shipped = {os.path.basename(path)[:-len(".exr")]: path for folder in folders
               for path in sorted(glob.glob(os.path.join(folder, "*", "datafiles", "studiolights", "world", "*.exr")))}
    if name not in shipped:
        raise ProbeError(f"no bundled HDRI named {name!r}" + (f" (available: {', '.join(sorted(shipped))})"
                                                               if shipped else " (the bpy module is not installed)"))
    return shipped[name]


def run(arguments):
    probe_paths = [bundled_probe(probe[len(BUNDLED_PREFIX):]) if probe.startswith(BUNDLED_PREFIX) else probe
                   for probe in arguments.probes]
    weights = arguments.weights or [1.0] * len(probe_paths)
    if len(weights) != len(probe_paths):
        raise ProbeError(f"--weights: {len(weights)} weight(s) for {len(probe_paths)} probe(s); give one per PROBE")
    outputs = {"-o": arguments.output}
    if arguments.overlay is not None:
        outputs["--overlay"] = arguments.overlay
    require_separate_files(probe_paths, outputs)
    for option, path in outputs.items():
        require_writable(path, option)
    output_format = chosen_format(arguments.output, arguments.format)
    options = dataclasses.replace(ExtractionOptions.of(arguments), format=output_format)
    made = probe_file_lights(probe_paths, weights, options)
    if made.warning:
        print(f"warning: {made.warning}", file=sys.stderr)
    written = []
    try:
        if arguments.overlay is not None:
            write_png(arguments.overlay, overlay_png_pixels(made.radiance, made.light_set))
            written.append(arguments.overlay)
        write_light_list(arguments.output, made.document, output_format)
    except BaseException:
        for path in written:
            os.unlink(path)
        raise
    print(summary_line(made, probe_paths, weights, arguments.output))


def summary_line(made, probe_paths, weights, output):
    light_set, error, total = made.light_set, made.document["irradiance_error"], made.light_set.total_rgb
    described = " + ".join(f"{weight:g} x {path}" for path, weight in zip(probe_paths, weights)) \
        if len(probe_paths) > 1 else probe_paths[0]
    return (f"{len(light_set.lights)} lights from {described} ({light_set.width}x{light_set.height}) by "
            f"{light_set.method}: read {made.seconds['read']:.2f} s, extract {made.seconds['extract']:.2f} s; total "
            f"irradiance rgb ({total[0]:.4g}, {total[1]:.4g}, {total[2]:.4g}) W/m^2; irradiance error "
            f"rms {error['rms']:.2%}, max {error['max']:.2%} -> {output}")


def require_separate_files(probe_paths, outputs):
    """Refuse an output that is a probe or another output, however it is spelled: through
    symbolic links (realpath), hard links and case-insensitive file systems (samefile)."""
    written = list(outputs.items())
    for index, (option, path) in enumerate(written):
        for probe in probe_paths:
            if _same_file(path, probe):
                raise ProbeError(f"{option} {path} is the probe {probe} itself: writing it would destroy the "
                                 "probe; choose another file name")
        for other_option, other_path in written[:index]:
            if _same_file(path, other_path):
                raise ProbeError(f"{option} {path} and {other_option} {other_path} are the same file: one would "
                                 "overwrite the other; choose two file names")


def _same_file(first, second):
    if os.path.exists(first) and os.path.exists(second):
        return os.path.samefile(first, second)
    return os.path.normcase(os.path.realpath(first)) == os.path.normcase(os.path.realpath(second))


def main(argv=None, prog=PROG):
    arguments = build_parser(prog).parse_args(argv)
    try:
        run(arguments)
    except (ProbeError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except MemoryError as error:  # NumPy's message says how much it needed
        print(f"error: out of memory: {error or 'the probe needs more memory than is free'}", file=sys.stderr)
        return 1
    return 0
