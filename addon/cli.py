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

from .core.extract import METHODS, extract_lights
from .core.horizon import horizon_is_a_row
from .core.irradiance import CoarseCells, ProbeIrradiance, irradiance_error
from .core.light_formats import FORMATS, chosen_format, write_light_list
from .core.light_list import light_list_document
from .core.lights import SUN_ANGLE_RULES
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
    extract.add_argument("--method", choices=sorted(METHODS), default="median-cut",
                         help="median-cut (Debevec 2006: equal-energy halves) or variance (Viriyothai & "
                              "Debevec 2009: cuts that minimise the halves' energy-weighted spread; "
                              "usually lower irradiance error); default median-cut")
    extract.add_argument("--weights", type=positive_number, nargs="+", metavar="W",
                         help="one positive weight per PROBE, as a Mix Shader's factors or Add Shader's "
                              "sum (default 1 each: the probes added)")
    extract.add_argument("--rotation", type=finite_number, nargs=3, default=(0.0, 0.0, 0.0),
                         metavar=("DEG_X", "DEG_Y", "DEG_Z"),
                         help="a Mapping node's XYZ Euler rotation of the Environment Texture, in degrees "
                              "(one rotation for all probes)")
    extract.add_argument("--strength", type=positive_number, default=1.0,
                         help="the world's Background strength, a positive number (default 1)")
    extract.add_argument("--horizon-split", action="store_true",
                         help="cut along the world's horizon first, so that no light stands for sky and ground at "
                              "once (needs a --rotation about Z only; otherwise a warning and no split)")
    extract.add_argument("--sun-angle", choices=SUN_ANGLE_RULES, default="region",
                         help="each light's sun_angle (its angular diameter, for soft shadows): hard (0), region "
                              "(the cone of its region's solid angle) or spread (the cone its energy is spread "
                              "over); default region")
    extract.add_argument("--angle-scale", type=non_negative_number, default=1.0,
                         help="factor on every sun_angle (default 1)")
    extract.add_argument("--force-aspect", action="store_true", help="accept an image that is not 2:1")
    return parser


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
    started = time.perf_counter()
    sources = [MapSource(prepare_radiance(read_probe_pixels(path), arguments.force_aspect, name=path), weight,
                         euler_xyz_matrix(arguments.rotation)) for path, weight in zip(probe_paths, weights)]
    world = mix_world_maps(sources)
    radiance = world.radiance
    loaded = time.perf_counter()
    horizon_split = arguments.horizon_split and horizon_is_a_row(world.lookup_matrix)
    if arguments.horizon_split and not horizon_split:
        print("warning: --rotation tilts the world's up axis, so its horizon is no row of the image: no horizon "
              "split", file=sys.stderr)
    cells = CoarseCells(*radiance.shape[:2])
    light_set = extract_lights(radiance, arguments.count, method=arguments.method,
                               rotation_euler_deg=arguments.rotation, lookup_matrix=world.lookup_matrix,
                               strength_scale=arguments.strength * world.strength_scale, horizon_split=horizon_split,
                               irradiance_cells=cells)
    extracted = time.perf_counter()
    error = irradiance_error(ProbeIrradiance(cells=cells), light_set)
    largest = next(k for k, source in enumerate(sources) if source.radiance.shape[:2] == radiance.shape[:2])
    extra = {"irradiance_error": error}
    if len(sources) > 1:
        extra["sources"] = [{"path": os.path.abspath(path), "sha256": file_sha256(path), "weight": weight,
                             "width": source.radiance.shape[1], "height": source.radiance.shape[0]}
                            for path, weight, source in zip(probe_paths, weights, sources)]
    document = light_list_document(light_set, os.path.abspath(probe_paths[largest]),
                                   file_sha256(probe_paths[largest]), extra=extra, sun_angle_rule=arguments.sun_angle,
                                   sun_angle_scale=arguments.angle_scale)
    written = []
    try:
        if arguments.overlay:
            write_png(arguments.overlay, overlay_png_pixels(radiance, light_set))
            written.append(arguments.overlay)
        write_light_list(arguments.output, document, output_format)
    except BaseException:
        for path in written:
            os.unlink(path)
        raise
    total = light_set.total_rgb
    described = " + ".join(f"{weight:g} x {path}" for path, weight in zip(probe_paths, weights)) \
        if len(probe_paths) > 1 else probe_paths[0]
    print(f"{len(light_set.lights)} lights from {described} ({light_set.width}x{light_set.height}) by "
          f"{light_set.method}: read {loaded - started:.2f} s, extract {extracted - loaded:.2f} s; total "
          f"irradiance rgb ({total[0]:.4g}, {total[1]:.4g}, {total[2]:.4g}) W/m^2; irradiance error "
          f"rms {error['rms']:.2%}, max {error['max']:.2%} -> {arguments.output}")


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


def main(argv=None):
    arguments = build_parser().parse_args(argv)
    try:
        run_extract(arguments)
    except (ProbeError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except MemoryError as error:  # NumPy's message says how much it needed
        print(f"error: out of memory: {error or 'the probe needs more memory than is free'}", file=sys.stderr)
        return 1
    return 0
