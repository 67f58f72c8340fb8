"""Few lights that count (issue 24): the irradiance error of SH9, the median cut, the variance cut and
the fit at few lights, on every lat-long probe in ../shared/hdri and Blender's bundled ones, each
as stored and turned, and the fit's time.

    nice -n 10 .venv/bin/python benchmarks/few_lights.py [--counts 1 2 4 8 16 64] [--timing-sizes 4096 8192]

Prints Markdown: one table of RMS errors (relative to the probe's mean irradiance, hard suns,
addon/core/irradiance.py), the issue's "Done when" checks, and a table of extraction times.
A turned probe is resampled through the rotation TURN (the pixels move, as a turned HDRI's would
in a new image, so the cuts meet a new grid), not just looked up through it, which would score
the same as the stored one. A probe "has a sun" where at least SUN_SHARE of its energy comes from
its brightest SUN_SOLID_ANGLE of sky (a cone of about 1.1 degrees).
"""

import argparse
import glob
import importlib.util
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from addon.core.color import luminance  # noqa: E402
from addon.core.extract import extract_lights  # noqa: E402
from addon.core.irradiance import ProbeIrradiance, irradiance_error  # noqa: E402
from addon.core.probe import prepare_radiance  # noqa: E402
from addon.core.probe_file import read_probe_pixels  # noqa: E402
from addon.core.sphere import euler_xyz_matrix, row_solid_angles  # noqa: E402
from addon.core.spherical_harmonics import sh9_coefficients, sh9_irradiance_error  # noqa: E402
from addon.core.world_mix import resample  # noqa: E402

SHARED_HDRI = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "hdri")
NOT_LAT_LONG = {os.path.join("angular", "uffizi_probe-128.exr")}
TURN = (23.0, 41.0, 7.0)  # XYZ Euler degrees
SUN_SHARE, SUN_SOLID_ANGLE = 0.2, 1e-4 * 4.0 * np.pi
COMPARED = ("median-cut", "variance", "fit")


def probe_paths(root):
    shared = sorted(glob.glob(os.path.join(root, "*", "*.hdr")) + glob.glob(os.path.join(root, "*", "*.exr")))
    shared = [path for path in shared if os.path.relpath(path, root) not in NOT_LAT_LONG]
    spec = importlib.util.find_spec("bpy")
    folders = list(spec.submodule_search_locations or []) if spec else []
    bundled = sorted(path for folder in folders
                     for path in glob.glob(os.path.join(folder, "*", "datafiles", "studiolights", "world", "*.exr")))
    return [(os.path.relpath(path, root), path) for path in shared] + \
        [("bundled:" + os.path.basename(path)[:-4], path) for path in bundled]


def has_sun(radiance):
    height, width = radiance.shape[:2]
    solid = np.broadcast_to(row_solid_angles(height, width)[:, None], (height, width)).ravel()
    energy = luminance(radiance.astype(np.float64)).ravel() * solid
    order = np.argsort(energy)[::-1]
    within = np.cumsum(solid[order]) <= SUN_SOLID_ANGLE
    return float(energy[order][within].sum() / energy.sum()) >= SUN_SHARE


def probe_row(name, radiance, counts):
    probe = ProbeIrradiance(radiance)
    row = {"probe": name, "sun": has_sun(radiance),
           "sh9": sh9_irradiance_error(probe, sh9_coefficients(radiance))["rms"]}
    for method in COMPARED:
        for count in counts:
            started = time.perf_counter()
            light_set = extract_lights(radiance, count, method=method)
            row[method, count, "seconds"] = time.perf_counter() - started
            row[method, count] = irradiance_error(probe, light_set)["rms"]
            if method == "fit":
                total = np.sum(radiance.astype(np.float64) * row_solid_angles(*radiance.shape[:2])[:, None, None],
                               axis=(0, 1))
                row[method, count, "total"] = float(np.max(np.abs(np.array(light_set.total_rgb) - total) / total))
    return row


def checks(rows, counts):
    """The issue's "Done when" targets over every row: (statement, failing probes)."""
    wanted = []
    if 8 in counts:
        wanted += [("N = 8: fit <= 0.5 x variance", lambda r: r["fit", 8] <= 0.5 * r["variance", 8]),
                   ("N = 8: fit <= 1.25 x SH9", lambda r: r["fit", 8] <= 1.25 * r["sh9"]),
                   ("N = 8, probes with a sun: fit <= SH9", lambda r: not r["sun"] or r["fit", 8] <= r["sh9"])]
    if 4 in counts:
        wanted.append(("N = 4: fit <= 0.6 x variance", lambda r: r["fit", 4] <= 0.6 * r["variance", 4]))
    if 16 in counts:
        wanted.append(("N = 16: fit <= 0.5 x SH9", lambda r: r["fit", 16] <= 0.5 * r["sh9"]))
    if 64 in counts:
        wanted.append(("N = 64: fit <= variance", lambda r: r["fit", 64] <= r["variance", 64]))
    wanted.append(("total exact to 1e-9 relative", lambda r: all(r["fit", n, "total"] <= 1e-9 for n in counts)))
    return [(statement, [r["probe"] for r in rows if not test(r)]) for statement, test in wanted]


def timing(path, sizes, counts):
    """Seconds of whole extractions (probe in memory) of ``path`` box-upsampled to each width in ``sizes``."""
    radiance = prepare_radiance(read_probe_pixels(path), force_aspect=True)
    lines = []
    for width in sizes:
        factor = width // radiance.shape[1]
        big = np.repeat(np.repeat(radiance, factor, axis=0), factor, axis=1)
        for count in counts:
            seconds = {}
            for method in ("variance", "fit"):
                started = time.perf_counter()
                extract_lights(big, count, method=method)
                seconds[method] = time.perf_counter() - started
            lines.append(f"| {big.shape[1]}x{big.shape[0]} | {count} | {seconds['variance']:.2f} | "
                         f"{seconds['fit']:.2f} | {seconds['fit'] - seconds['variance']:.2f} |")
        del big
    return lines


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[1, 2, 4, 8, 16, 64])
    parser.add_argument("--root", default=SHARED_HDRI)
    parser.add_argument("--timing-sizes", type=int, nargs="*", default=[4096, 8192])
    parser.add_argument("--timing-probe", default=os.path.join(SHARED_HDRI, "polyhaven_1k", "noon_grass_1k.hdr"))
    arguments = parser.parse_args()
    counts = arguments.counts
    short = [n for n in (4, 8, 16) if n in counts]
    print(f"turn: {TURN} degrees (XYZ Euler); RMS irradiance error relative to the mean, hard suns\n")
    print("| probe | sun | SH9 | median cut N = " + " / ".join(map(str, short)) + " | variance N = "
          + " / ".join(map(str, counts)) + " | fit N = " + " / ".join(map(str, counts)) + " | fit s N = "
          + " / ".join(map(str, counts)) + " |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    turn = euler_xyz_matrix(TURN)
    for name, path in probe_paths(arguments.root):
        stored = prepare_radiance(read_probe_pixels(path), force_aspect=True, name=path)
        for label, radiance in ((name, stored), (name + " turned", resample(stored, turn, *stored.shape[1::-1]))):
            row = probe_row(label, radiance, counts)
            rows.append(row)
            print(f"| {label} | {'yes' if row['sun'] else ''} | {row['sh9']:.2%} | "
                  + " / ".join(f"{row['median-cut', n]:.2%}" for n in short) + " | "
                  + " / ".join(f"{row['variance', n]:.2%}" for n in counts) + " | "
                  + " / ".join(f"{row['fit', n]:.2%}" for n in counts) + " | "
                  + " / ".join(f"{row['fit', n, 'seconds']:.2f}" for n in counts) + " |", flush=True)
    print()
    for statement, failing in checks(rows, counts):
        print(f"- {statement}: {'met' if not failing else 'NOT met on ' + ', '.join(failing)}"
              f" ({len(rows) - len(failing)} of {len(rows)})")
    if arguments.timing_sizes:
        print("\n| size | N | variance s | fit s | fit - variance s |\n|---|---|---|---|---|")
        print("\n".join(timing(arguments.timing_probe, arguments.timing_sizes, [8, 64])))
    print(f"\nload: {os.getloadavg()}")


if __name__ == "__main__":
    main()
