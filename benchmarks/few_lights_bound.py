"""How low the irradiance error of N hard suns can go: the fit from its own starts and many random ones.

The fit (addon/core/fit_lights.py) is compared with SH9 and the variance cut on the probes where
issue 24's targets are missed and on a uniform sky, where SH9 is exact and no handful of suns is.

    nice -n 10 .venv/bin/python benchmarks/few_lights_bound.py [--starts 64] [--counts 4 8 16] [-- PROBE ...]

Each random start is a set of N directions drawn evenly over the sphere (seeded); every start goes
through the fit's own Levenberg-Marquardt steps, and the best fit is scored exactly as the fit is
(irradiance.relative_error on the 1000 scoring normals, which the fit never sees). Prints Markdown.
"""

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from addon.core.color import luminance  # noqa: E402
from addon.core.extract import extract_lights  # noqa: E402
from addon.core.fit_lights import cell_summary, fit_to_cells  # noqa: E402
from addon.core.irradiance import ProbeIrradiance, irradiance_error, relative_error  # noqa: E402
from addon.core.probe import ProbeError, prepare_radiance  # noqa: E402
from addon.core.probe_file import read_probe_pixels  # noqa: E402
from addon.core.spherical_harmonics import sh9_coefficients, sh9_irradiance_error  # noqa: E402

from few_lights import SHARED_HDRI, probe_paths  # noqa: E402

MISSED = ("blender_world/sunset.exr", "debevec_latlong/beach_probe_latlong.hdr",
          "polyhaven_1k/aristea_wreck_puresky_1k.hdr", "blender_world/studio.exr",
          "angular/uffizi_latlong_env-128_oiio-maketx-ref.exr", "debevec_latlong/rnl_probe_latlong.hdr")
UNIFORM = "uniform sky (synthetic, 128 x 64)"


def random_starts(count, starts, seed):
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(starts, count, 3))
    return directions / np.linalg.norm(directions, axis=2, keepdims=True)


def fit_error(probe, summary, variance, extra_starts=()):
    """The RMS irradiance error of the fit to CellSummary ``summary`` from the ``variance`` cut's light set, its
    own starts and ``extra_starts``."""
    fit = fit_to_cells(summary, len(variance.lights), [light.direction for light in variance.lights], extra_starts)
    lights_irradiance = np.maximum(probe.normals @ fit.directions.T, 0.0) @ luminance(fit.rgb)
    return relative_error(probe, lights_irradiance)["rms"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("probes", nargs="*", help=f"probe files (default: {', '.join(MISSED)} under "
                                                  f"{SHARED_HDRI}, the bundled sunset and studio, and a uniform sky)")
    parser.add_argument("--starts", type=int, default=64, help="random starts per probe and count (default 64)")
    parser.add_argument("--counts", type=int, nargs="+", default=[4, 8, 16])
    parser.add_argument("--seed", type=int, default=1)
    arguments = parser.parse_args()
    if arguments.probes:
        named = [(path, path) for path in arguments.probes]
    else:
        named = [(name, path) for name, path in probe_paths(SHARED_HDRI)
                 if name in MISSED or name in ("bundled:sunset", "bundled:studio")] + [(UNIFORM, None)]
    print(f"best of the fit's own starts and {arguments.starts} random ones; RMS irradiance error relative to "
          "the mean, hard suns\n")
    print("| probe | N | SH9 | variance | fit | fit, best of all starts | best / SH9 | best / variance |")
    print("|---|---|---|---|---|---|---|---|")
    for name, path in named:
        if path is None:
            radiance = np.ones((64, 128, 3), np.float32)
        else:
            try:
                radiance = prepare_radiance(read_probe_pixels(path), force_aspect=True, name=path)
            except ProbeError as error:
                parser.exit(2, f"{parser.prog}: error: {error}\n")
        probe, summary = ProbeIrradiance(radiance), cell_summary(radiance)
        sh9 = sh9_irradiance_error(probe, sh9_coefficients(radiance))["rms"]
        for count in arguments.counts:
            cut = extract_lights(radiance, count, method="variance")
            variance = irradiance_error(probe, cut)["rms"]
            fit = fit_error(probe, summary, cut)
            best = fit_error(probe, summary, cut, random_starts(count, arguments.starts, arguments.seed))
            print(f"| {name} | {count} | {sh9:.3%} | {variance:.3%} | {fit:.3%} | {best:.3%} | "
                  f"{best / sh9 if sh9 > 0.0 else np.inf:.2f} | {best / variance:.2f} |", flush=True)
    print(f"\nload: {os.getloadavg()}")


if __name__ == "__main__":
    main()
