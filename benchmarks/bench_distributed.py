"""Comparisons and extract-many on a local Dask cluster against the sequential runs.

    python benchmarks/bench_distributed.py [--parts default overhead extract-many] [--resolution-percent 50]

default      the default comparison (two bundled probes, 18 renders) sequentially and with --workers 2,
             wall clock of each whole command (cluster start included); target: --workers 2 no slower
overhead     one worker (--workers 1) making 300x166 16-spp lamp and world renders of forest.exr: what a
             task costs beside its render, from results.json: the scene load every render pays
             (sequential ones too) and the cluster's own share (input copy, the EXR's bytes back
             through the worker and the scheduler, writing it); target: under 10 % of the render
extract-many the lat-long probes of ../shared/hdri (23 found; the angular one and the pbrt renders are
             refused as bad probes) at -n 64, sequentially, with --workers 1 and with --workers 2;
             target: --workers 2 at least 1.7x faster than --workers 1

Every run writes into a fresh folder under --out. Wall-clock times on a shared machine are noisy:
the CPU and the load average before and after each part are printed (benchmarks/machine.py), with a
warning above a load of 1; rerun on an idle machine for docs/measurements.md.
"""

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from machine import load_average, machine_report  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMPARE = os.path.join(REPO, "addon", "compare.py")
SHARED_HDRI = os.path.join(os.path.dirname(REPO), "shared", "hdri")


def timed(command, out):
    """(wall seconds, stderr) of ``command`` run in a fresh ``out``; its exit status must be 0 or 1 (bad probes)."""
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    result = subprocess.run(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - start
    if result.returncode not in (0, 1):
        sys.exit(f"{' '.join(command)} failed:\n{result.stderr[-3000:]}")
    return seconds, result.stderr


def default_run(arguments):
    common = [sys.executable, COMPARE, "--resolution-percent", str(arguments.resolution_percent)]
    times = {}
    for name, extra in (("sequential", []), ("workers2", ["--workers", "2"])):
        out = os.path.join(arguments.out, name)
        times[name] = timed(common + extra + ["--out", out], out)[0]
    sequential, workers = times["sequential"], times["workers2"]
    print(f"default comparison at {arguments.resolution_percent} %: sequential {sequential:.1f} s, --workers 2 "
          f"{workers:.1f} s ({sequential / workers:.2f}x)")


def overhead(arguments):
    import bpy

    forest = os.path.join(bpy.utils.system_resource("DATAFILES", path="studiolights/world"), "forest.exr")
    out = os.path.join(arguments.out, "overhead")
    timed([sys.executable, COMPARE, "--workers", "1", "--hdri", forest, "--counts", "4", "16", "64", "256",
           "--world-samples", "16", "--samples", "16", "--reference-samples", "16", "--resolution-percent", "50",
           "--out", out], out)
    with open(os.path.join(out, "results.json"), encoding="utf-8") as stream:
        renders = json.load(stream)["renders"]
    print(f"{'render':<32} {'render s':>9} {'scene load s':>13} {'cluster s':>10} {'cluster/render':>15}")
    shares = []
    for entry in renders:
        if entry["samples"] != 16:
            continue
        task = entry["cluster"]
        scene_load = task["process_seconds"] - entry["render_seconds"] - (entry["setup_seconds"] or 0.0)
        own = task["task_seconds"] - task["process_seconds"] + task["fetch_seconds"] + task["store_seconds"]
        shares.append(own / entry["render_seconds"])
        name = f"{entry['method']} {entry['count'] or ''}".strip()
        print(f"{name:<32} {entry['render_seconds']:>9.2f} {scene_load:>13.3f} {own:>10.3f} "
              f"{own / entry['render_seconds']:>14.1%}")
    print(f"the cluster's own cost per task: median {statistics.median(shares):.1%} of a 300x166 16-spp render "
          "(the scene load is paid by sequential renders as well)")


def extract_many(arguments):
    base = [sys.executable, "-m", "addon", "extract-many", SHARED_HDRI, "-n", "64"]
    times, phases = {}, {}
    for name, extra in (("sequential", []), ("workers 1", ["--workers", "1"]), ("workers 2", ["--workers", "2"])):
        out = os.path.join(arguments.out, "extract-" + name.replace(" ", ""))
        times[name], stderr = timed(base + ["--out", out] + extra, out)
        phases[name] = float(re.search(r"extracted in ([0-9.]+) s", stderr).group(1))
        with open(os.path.join(out, "summary.json"), encoding="utf-8") as stream:
            probes = json.load(stream)["probes"]
        done = [p for p in probes if p["error"] is None]
        print(f"extract-many {name}: {times[name]:.1f} s in all, {phases[name]:.1f} s from the first probe to the "
              f"last ({len(done)} probes, {len(probes) - len(done)} bad; {sum(p['seconds'] for p in done):.1f} s "
              "inside the extractions)")
    print(f"extract-many: --workers 2 is {times['workers 1'] / times['workers 2']:.2f}x --workers 1 in all, "
          f"{phases['workers 1'] / phases['workers 2']:.2f}x from the first probe to the last "
          f"({times['sequential'] / times['workers 2']:.2f}x the sequential command)")


PARTS = {"default": default_run, "overhead": overhead, "extract-many": extract_many}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    parser.add_argument("--resolution-percent", type=int, default=50,
                        help="of the default comparison (default 50, the default run's own)")
    parser.add_argument("--out", default=os.path.join(REPO, "out", "bench-distributed"))
    arguments = parser.parse_args()
    for part in arguments.parts:
        before = load_average()
        PARTS[part](arguments)
        print(f"[{part}] {machine_report([before, load_average()])}", flush=True)


if __name__ == "__main__":
    main()
