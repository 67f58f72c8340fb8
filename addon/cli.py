"""Command line: ``python -m addon extract PROBE -n 64 -o lights.json``.

Runs the core in plain Python, without Blender. Every failure is one line on stderr and a
non-zero exit, and no output file is left half-written.
"""

import argparse
import glob
import importlib.util
import os
import sys
import time

from .core.extract import METHODS, extract_lights
from .core.irradiance import CoarseCells, ProbeIrradiance, irradiance_error
from .core.light_list import light_list_document, write_json_atomically
from .core.overlay import overlay_png_pixels
from .core.png import write_png
from .core.probe import ProbeError, prepare_radiance
from .core.probe_file import file_sha256, read_probe_pixels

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


def build_parser():
    parser = argparse.ArgumentParser(
        prog="python -m addon",
        description="Median Cut Lights: turn a lat-long HDR light probe into directional (sun) lights.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    extract = commands.add_parser(
        "extract", help="split a probe into N lights and write the light-list JSON",
        description="Split a lat-long probe into N equal-energy regions (Debevec's median cut) and write "
                    "one light per region as light-list JSON (see README, 'Light-list JSON').",
        epilog="Directions are Blender world space (Z up, image centre along +X); rgb and strength are "
               "a Blender sun's irradiance in W/m^2. The irradiance error printed and stored in the JSON "
               "compares the lights' diffuse irradiance with the probe's over 1000 normals (luminance, "
               "relative to the probe's mean irradiance). Example: python -m addon extract bundled:forest "
               "-n 64 -o lights.json --overlay regions.png")
    extract.add_argument("probe", metavar="PROBE",
                         help="an OpenEXR (.exr) or Radiance (.hdr) lat-long image, or bundled:NAME for an "
                              "HDRI shipped with Blender (forest, city, courtyard, interior, night, studio, "
                              "sunrise, sunset)")
    extract.add_argument("-n", "--count", type=int, default=64,
                         help="number of lights, any integer from 1 to the pixel count (default 64)")
    extract.add_argument("-o", "--output", required=True, help="light-list JSON to write")
    extract.add_argument("--overlay", metavar="PNG", help="also write the probe with every region and centroid drawn")
    extract.add_argument("--method", choices=sorted(METHODS), default="median-cut",
                         help="median-cut (Debevec 2006: equal-energy halves) or variance (Viriyothai & "
                              "Debevec 2009: cuts that minimise the halves' energy-weighted spread; "
                              "usually lower irradiance error); default median-cut")
    extract.add_argument("--rotation", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("DEG_X", "DEG_Y", "DEG_Z"),
                         help="a Mapping node's XYZ Euler rotation of the Environment Texture, in degrees")
    extract.add_argument("--strength", type=float, default=1.0, help="the world's Background strength (default 1)")
    extract.add_argument("--force-aspect", action="store_true", help="accept an image that is not 2:1")
    return parser


def run_extract(arguments):
    probe_path = (bundled_probe(arguments.probe[len(BUNDLED_PREFIX):])
                  if arguments.probe.startswith(BUNDLED_PREFIX) else arguments.probe)
    outputs = [arguments.output] + ([arguments.overlay] if arguments.overlay else [])
    for path in outputs:
        require_writable(path)
    if not arguments.strength >= 0.0:
        raise ProbeError(f"--strength must be a non-negative number, got {arguments.strength}")
    started = time.perf_counter()
    radiance = prepare_radiance(read_probe_pixels(probe_path), arguments.force_aspect, name=probe_path)
    loaded = time.perf_counter()
    cells = CoarseCells(*radiance.shape[:2])
    light_set = extract_lights(radiance, arguments.count, method=arguments.method,
                               rotation_euler_deg=arguments.rotation, strength_scale=arguments.strength,
                               irradiance_cells=cells)
    extracted = time.perf_counter()
    error = irradiance_error(ProbeIrradiance(cells=cells), light_set)
    document = light_list_document(light_set, os.path.abspath(probe_path), file_sha256(probe_path),
                                   extra={"irradiance_error": error})
    written = []
    try:
        if arguments.overlay:
            write_png(arguments.overlay, overlay_png_pixels(radiance, light_set))
            written.append(arguments.overlay)
        write_json_atomically(arguments.output, document)
    except BaseException:
        for path in written:
            os.unlink(path)
        raise
    total = light_set.total_rgb
    print(f"{len(light_set.lights)} lights from {probe_path} ({light_set.width}x{light_set.height}) by "
          f"{light_set.method}: read {loaded - started:.2f} s, extract {extracted - loaded:.2f} s; total "
          f"irradiance rgb ({total[0]:.4g}, {total[1]:.4g}, {total[2]:.4g}) W/m^2; irradiance error "
          f"rms {error['rms']:.2%}, max {error['max']:.2%} -> {arguments.output}")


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
