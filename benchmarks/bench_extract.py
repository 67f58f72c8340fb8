"""Time and memory of light extraction once the probe is in memory.

    .venv/bin/python benchmarks/bench_extract.py [--sizes 4096 8192] [--counts 256] [--methods median-cut]
        [--irradiance]

Probes are a real HDRI (Blender's bundled forest.exr, or ../shared/hdri's noon_grass with a
strong sun) upsampled to each width, so the split pattern is realistic. Peak MB is the
largest extra memory NumPy allocated during extraction (tracemalloc), beside the float32
image (the variance method's budget is 1.5x the image). benchmarks/bench_end_to_end.py
measures whole processes from the file on disk. ``--irradiance`` adds, per resolution, the time
to compute the probe's irradiance at the error's normals (once per probe) and one
irradiance_error of a light set.
"""

import argparse
import os
import sys
import time
import tracemalloc

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from machine import load_average, machine_report  # noqa: E402

from addon.extract import bundled_probe  # noqa: E402
from addon.core.extract import METHODS, extract_lights  # noqa: E402
from addon.core.irradiance import ProbeIrradiance, irradiance_error  # noqa: E402
from addon.core.probe import prepare_radiance  # noqa: E402
from addon.core.probe_file import read_probe_pixels  # noqa: E402


def source_probe():
    shared = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "..", "shared", "hdri",
                          "polyhaven_1k", "noon_grass_1k.hdr")
    path = shared if os.path.exists(shared) else bundled_probe("forest")
    return path, prepare_radiance(read_probe_pixels(path))


def upsampled(radiance, width):
    factor = width // radiance.shape[1]
    return np.repeat(np.repeat(radiance, factor, axis=0), factor, axis=1) if factor > 1 else radiance


def measure(radiance, count, method, repeats):
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        extract_lights(radiance, count, method=method)
        best = min(best, time.perf_counter() - started)
    tracemalloc.start()
    extract_lights(radiance, count, method=method)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return best, peak / 2**20


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[4096, 8192], help="probe widths (height = width/2)")
    parser.add_argument("--counts", type=int, nargs="+", default=[256])
    parser.add_argument("--methods", nargs="+", default=["median-cut"], choices=sorted(METHODS))
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per case; the best is shown")
    parser.add_argument("--irradiance", action="store_true", help="also time the irradiance error")
    arguments = parser.parse_args()
    loads = [load_average()]
    path, base = source_probe()
    print(f"source: {path}; best of {arguments.repeats}")
    print("| resolution | N | method | seconds | peak extra MB | image MB | peak / image |")
    print("|---|---|---|---|---|---|---|")
    for width in arguments.sizes:
        radiance = upsampled(base, width)
        image_mb = radiance.nbytes / 2**20
        for method in arguments.methods:
            for count in arguments.counts:
                seconds, peak_mb = measure(radiance, count, method, arguments.repeats)
                print(f"| {radiance.shape[1]}x{radiance.shape[0]} | {count} | {method} | {seconds:.3f} | "
                      f"{peak_mb:.0f} | {image_mb:.0f} | {peak_mb / image_mb:.2f} |", flush=True)
        if arguments.irradiance:
            print(irradiance_timing(radiance, arguments.counts[-1], arguments.repeats), flush=True)
        del radiance
    print(machine_report(loads + [load_average()]))


def irradiance_timing(radiance, count, repeats):
    light_set = extract_lights(radiance, count)
    setup = error = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        probe_irradiance = ProbeIrradiance(radiance)
        checked = time.perf_counter()
        irradiance_error(probe_irradiance, light_set)
        setup, error = min(setup, checked - started), min(error, time.perf_counter() - checked)
    return (f"irradiance error at {radiance.shape[1]}x{radiance.shape[0]}: probe side {setup:.3f} s "
            f"(once per probe), {count} lights {error * 1000:.1f} ms")


if __name__ == "__main__":
    main()
