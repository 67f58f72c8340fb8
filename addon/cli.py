"""Command line: ``python -m addon extract PROBE -n 64 -o lights.json``.

Runs the core in plain Python, without Blender. Every failure is one line on stderr and a
non-zero exit, and no output file is left half-written.
"""

import argparse
import glob
import importlib.util
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from .core.extract import METHODS, extract_lights
from .core.horizon import horizon_is_a_row
from .core.irradiance import CoarseCells, ProbeIrradiance, irradiance_error
from .core.light_formats import FORMATS, chosen_format, write_light_list
from .core.light_list import light_list_document
from .core.lights import SUN_ANGLE_RULES, LightSet
from .core.overlay import overlay_png_pixels
from .core.png import write_png
from .core.probe import ProbeError, prepare_radiance
from .core.probe_file import file_sha256, read_probe_pixels
from .core.sphere import euler_xyz_matrix
from .core.world_mix import MapSource, mix_world_maps

BUNDLED_PREFIX = "bundled:"


def bundled_probe(name):
    """Path of one of the HDRIs shipped inside the bpy module (studiolights/world/NAME.exr),
    found without importing bpy, so the CLI starts fast."""
    spec = importlib.util.find_spec("bpy")
    folders = list(spec.submodule_search_locations or []) if spec else []
    shipped = {os.path.basename(path)[:-len(".exr")]: path for folder in folders
               for path in sorted(glob.glob(os.path.join(folder, "*", "datafiles", "studiolights", "world", "*.exr")))}
    if name not in shipped:
        raise ProbeError(f"no bundled HDRI named {name!r}" + (f" (available: {', '.join(sorted(shipped))})"
                                                               if shipped else " (the bpy module is not installed)"))
    return shipped[name]


class CommandLineParser(argparse.ArgumentParser):
    """argparse whose mistakes are one line; the usage is printed only where an argument is
    missing, the one mistake the usage answers."""

    def error(self, message):
        if "required" in message or "expected" in message:
            super().error(message)
        self.exit(2, f"{self.prog}: error: {message}\n")


def finite_number(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def non_negative_number(text):
    value = finite_number(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative")
    return value


def positive_number(text):
    value = finite_number(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a positive number (a probe at 0 gives no light)")
    return value


def build_parser():
    parser = CommandLineParser(
        prog="python -m addon",
        description="Median Cut Lights: turn a lat-long HDR light probe into directional (sun) lights.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    extract = commands.add_parser(
        "extract", help="split a probe into N lights and write them as light-list JSON, USD or glTF",
        description="Split a lat-long probe into N equal-energy regions (Debevec's median cut) and write "
                    "one light per region as light-list JSON (see README, 'Light-list JSON'), USD or glTF 2.0 "
                    "(README, 'USD and glTF'). Several probes are lit together, as Add/Mix Shaders of their "
                    "Backgrounds would: their weighted sum is split.",
        epilog="Directions are Blender world space (Z up, image centre along +X); rgb and strength are "
               "a Blender sun's irradiance in W/m^2. The irradiance error printed and stored in the JSON "
               "compares the lights' diffuse irradiance with the probe's over 1000 normals (luminance, "
               "relative to the probe's mean irradiance). Example: python -m addon extract bundled:forest "
               "-n 64 -o lights.json --overlay regions.png; two probes: python -m addon extract sky.exr "
               "sun.hdr --weights 0.7 0.3 -n 64 -o lights.json")
    extract.add_argument("probes", nargs="+", metavar="PROBE",
                         help="an OpenEXR (.exr) or Radiance (.hdr) lat-long image, or bundled:NAME for an "
                              "HDRI shipped with Blender (forest, city, courtyard, interior, night, studio, "
                              "sunrise, sunset); several are summed with --weights, each bilinearly resampled "
                              "to the largest one's size where sizes differ")
    extract.add_argument("-n", "--count", type=int, default=64,
                         help="number of lights, any integer from 1 to the pixel count (default 64)")
    extract.add_argument("-o", "--output", required=True,
                         help="the file to write; its suffix picks the format: .json (light-list JSON), .usda, "
                              ".usd or .usdc (USD, needs usd-core), .gltf or .glb (glTF 2.0); any other is JSON")
    extract.add_argument("--format", choices=sorted(FORMATS),
                         help="write this format whatever the output's suffix")
    extract.add_argument("--overlay", metavar="PNG", help="also write the probe with every region and centroid drawn")
    extract.add_argument("--weights", type=positive_number, nargs="+", metavar="W",
                         help="one positive weight per PROBE, as a Mix Shader's factors or Add Shader's "
                              "sum (default 1 each: the probes added)")
    add_extraction_options(extract)
    add_extract_many(commands)
    return parser


def add_extraction_options(parser):
    """How a probe is split into lights: the options extract and extract-many share."""
    parser.add_argument("--method", choices=sorted(METHODS), default="median-cut",
                        help="median-cut (Debevec 2006: equal-energy halves) or variance (Viriyothai & "
                              "Debevec 2009: cuts that minimise the halves' energy-weighted spread; "
                              "usually lower irradiance error); default median-cut")
    parser.add_argument("--rotation", type=finite_number, nargs=3, default=(0.0, 0.0, 0.0),
                        metavar=("DEG_X", "DEG_Y", "DEG_Z"),
                        help="a Mapping node's XYZ Euler rotation of the Environment Texture, in degrees "
                              "(one rotation for all probes)")
    parser.add_argument("--strength", type=positive_number, default=1.0,
                        help="the world's Background strength, a positive number (default 1)")
    parser.add_argument("--horizon-split", action="store_true",
                        help="cut along the world's horizon first, so that no light stands for sky and ground at "
                              "once (needs a --rotation about Z only; otherwise a warning and no split)")
    parser.add_argument("--sun-angle", choices=SUN_ANGLE_RULES, default="region",
                        help="each light's sun_angle (its angular diameter, for soft shadows): hard (0), region "
                              "(the cone of its region's solid angle) or spread (the cone its energy is spread "
                              "over); default region")
    parser.add_argument("--angle-scale", type=non_negative_number, default=1.0,
                        help="factor on every sun_angle (default 1)")
    parser.add_argument("--force-aspect", action="store_true", help="accept an image that is not 2:1")


def run_extract(arguments):
    probe_paths = [bundled_probe(probe[len(BUNDLED_PREFIX):]) if probe.startswith(BUNDLED_PREFIX) else probe
                   for probe in arguments.probes]
    weights = arguments.weights or [1.0] * len(probe_paths)
    if len(weights) != len(probe_paths):
        raise ProbeError(f"--weights: {len(weights)} weight(s) for {len(probe_paths)} probe(s); give one per PROBE")
    outputs = {"-o": arguments.output}
    if arguments.overlay:
        outputs["--overlay"] = arguments.overlay
    require_separate_files(probe_paths, outputs)
    for path in outputs.values():
        require_writable(path)
    output_format = chosen_format(arguments.output, arguments.format)
    made = extract_document(probe_paths, weights, arguments)
    if made.warning:
        print(f"warning: {made.warning}", file=sys.stderr)
    light_set, error = made.light_set, made.document["irradiance_error"]
    written = []
    try:
        if arguments.overlay:
            write_png(arguments.overlay, overlay_png_pixels(made.radiance, light_set))
            written.append(arguments.overlay)
        write_light_list(arguments.output, made.document, output_format)
    except BaseException:
        for path in written:
            os.unlink(path)
        raise
    total = light_set.total_rgb
    described = " + ".join(f"{weight:g} x {path}" for path, weight in zip(probe_paths, weights)) \
        if len(probe_paths) > 1 else probe_paths[0]
    print(f"{len(light_set.lights)} lights from {described} ({light_set.width}x{light_set.height}) by "
          f"{light_set.method}: read {made.seconds['read']:.2f} s, extract {made.seconds['extract']:.2f} s; total "
          f"irradiance rgb ({total[0]:.4g}, {total[1]:.4g}, {total[2]:.4g}) W/m^2; irradiance error "
          f"rms {error['rms']:.2%}, max {error['max']:.2%} -> {arguments.output}")


@dataclass
class Extraction:
    """What extract_document made: the light list, the light set and the radiance it split, timings, and a
    warning to show (or None)."""
    document: dict
    light_set: LightSet
    radiance: np.ndarray
    seconds: dict  # read, extract, irradiance
    warning: str = None


def extract_document(probe_paths, weights, options, recorded=None):
    """The light list of ``probe_paths`` (their weighted sum) under the extraction options
    (add_extraction_options). ``recorded``: (path, sha256) the document gives each probe where the
    files read are copies of them (a cluster worker's)."""
    started = time.perf_counter()
    sources = [MapSource(prepare_radiance(read_probe_pixels(path), options.force_aspect, name=path), weight,
                         euler_xyz_matrix(options.rotation)) for path, weight in zip(probe_paths, weights)]
    world = mix_world_maps(sources)
    radiance = world.radiance
    loaded = time.perf_counter()
    horizon_split = options.horizon_split and horizon_is_a_row(world.lookup_matrix)
    warning = None
    if options.horizon_split and not horizon_split:
        warning = "--rotation tilts the world's up axis, so its horizon is no row of the image: no horizon split"
    cells = CoarseCells(*radiance.shape[:2])  # filled in extract_lights' own sweep over the image
    light_set = extract_lights(radiance, options.count, method=options.method,
                               rotation_euler_deg=options.rotation, lookup_matrix=world.lookup_matrix,
                               strength_scale=options.strength * world.strength_scale, horizon_split=horizon_split,
                               irradiance_cells=cells)
    extracted = time.perf_counter()
    extra = {"irradiance_error": irradiance_error(ProbeIrradiance(cells=cells), light_set)}
    largest = next(k for k, source in enumerate(sources) if source.radiance.shape[:2] == radiance.shape[:2])
    recorded = recorded or [(os.path.abspath(path), None) for path in probe_paths]
    recorded = [(path, sha256 or file_sha256(read)) for (path, sha256), read in zip(recorded, probe_paths)]
    if len(sources) > 1:
        extra["sources"] = [{"path": path, "sha256": sha256, "weight": weight,
                             "width": source.radiance.shape[1], "height": source.radiance.shape[0]}
                            for (path, sha256), weight, source in zip(recorded, weights, sources)]
    document = light_list_document(light_set, *recorded[largest], extra=extra, sun_angle_rule=options.sun_angle,
                                   sun_angle_scale=options.angle_scale)
    seconds = {"read": loaded - started, "extract": extracted - loaded, "irradiance": time.perf_counter() - extracted}
    return Extraction(document, light_set, radiance, seconds, warning)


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


def require_writable(path):
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise ProbeError(f"{path}: is a folder, expected a file name")
    if not os.path.isdir(folder):
        raise ProbeError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ProbeError(f"{path}: folder {folder} is not writable")


def add_extract_many(commands):
    many = commands.add_parser(
        "extract-many", help="a light list for every probe under a folder, resumably, on a Dask cluster if asked",
        description="Split every .exr, .hdr and .pic probe under FOLDER into N lights and write each light list to "
                    "DIR under the probe's relative path, with DIR/summary.csv and DIR/summary.json: each probe's "
                    "irradiance error, total irradiance and time. Probes done before with the same file and "
                    "settings are skipped; bad probes are listed and the rest go on (exit status 1 if any).",
        epilog="Example: python -m addon extract-many ../shared/hdri -n 64 --out out/library --workers 2")
    from .cluster import add_cluster_options
    from .comparison.options import positive_int

    many.add_argument("folder", metavar="FOLDER", help="the folder to search (with its subfolders) for probes")
    many.add_argument("-n", "--count", type=positive_int, default=64,
                      help="number of lights per probe, 1 to the probe's pixel count (default 64)")
    many.add_argument("--out", required=True, metavar="DIR", help="the folder for the light lists and summaries")
    many.add_argument("--format", choices=sorted(FORMATS), default="json",
                      help="light-list JSON (default), USD (.usda, needs usd-core) or glTF (.gltf)")
    many.add_argument("--overlay", action="store_true", help="also write each probe's regions as NAME-regions.png")
    many.add_argument("--force", action="store_true", help="extract every probe again, whatever DIR holds")
    add_extraction_options(many)
    add_cluster_options(many, "probe", "probes")


def main(argv=None):
    arguments = build_parser().parse_args(argv)
    if arguments.command == "extract-many":
        return main_extract_many(arguments)
    try:
        run_extract(arguments)
    except (ProbeError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except MemoryError as error:  # NumPy's message says how much it needed
        print(f"error: out of memory: {error or 'the probe needs more memory than is free'}", file=sys.stderr)
        return 1
    return 0


def main_extract_many(arguments):
    """Bad options, folders or clusters: one line and exit 2, as argparse's own mistakes."""
    from . import extract_many
    from .cluster import ClusterError, cluster_option_problem

    prog = "python -m addon extract-many"
    try:
        problem = cluster_option_problem(arguments) or format_problem(arguments.format)
        if problem:
            raise ClusterError(problem)
        return extract_many.run(arguments)
    except (ClusterError, extract_many.LibraryError) as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2


def format_problem(key):
    from .core.light_formats import unavailable_reason

    reason = unavailable_reason(key)
    return f"--format {key}: {reason}" if reason else None
