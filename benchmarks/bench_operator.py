"""Create Lights on an 8K EXR world: its first run in a fresh Blender process, and reruns with
another light count in the same session, as an artist who tries 16, 32, 64, then 256 lights makes them.

    .venv/bin/python benchmarks/bench_operator.py
    .venv/bin/python benchmarks/bench_operator.py --baseline /tmp/main     # alternated with another checkout
    .venv/bin/python benchmarks/bench_operator.py --record out/operator.md  # only on an idle machine
    .venv/bin/python benchmarks/bench_operator.py --profile 30             # where the first run's time goes

The world is Debevec's Grace Cathedral (../shared/hdri) upsampled bilinearly to 8192 x 4096 and written
once as a half-float ZIP EXR (or with --format hdr a run-length .hdr) to the temporary folder
(--probes), never into the repository. Each of
--repeats fresh processes imports bpy, registers the add-on, loads the image into an Environment
Texture world, runs Create Lights with 256 lights (the first run), then once with each of --counts (the
reruns, in that order, so each one changes the count); the table shows the median of the processes, the
process's wall time and peak resident memory, and what the add-on keeps between runs
(blender/world_cache.py). With --baseline, the same processes of another checkout's add-on alternate
with this one's.

Beside the figures stand the CPU's model and cores, the 1-minute load average before the runs and
after each round, and the cores other programs used during the runs (benchmarks/machine.py). Above
a load of 1 before the runs, or with other programs above 0.25 cores, the report says the figures
are not comparable, and --record refuses to write them unless --force.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

BENCHMARKS = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(BENCHMARKS)
sys.path.insert(0, REPO)  # the add-on, for --record (a session puts its own checkout first)
sys.path.insert(0, BENCHMARKS)

from machine import add_record_options, load_average, load_before_runs, machine_report, record  # noqa: E402
from probe_world import world_lit_by  # noqa: E402

WIDTH = 8192
FIRST_COUNT = 256


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--counts", type=int, nargs="+", default=[16, 32, 64, 256], help="the reruns' light counts")
    parser.add_argument("--format", default="exr", choices=["exr", "hdr"], help="the world's file: half ZIP EXR "
                                                                                 "(default) or run-length .hdr")
    parser.add_argument("--repeats", type=int, default=3, help="fresh processes of each checkout; the median is shown")
    parser.add_argument("--probes", default=os.path.join(tempfile.gettempdir(), "median-cut-benchmark-probes"),
                        help="folder for the 8K EXR (made on first use)")
    parser.add_argument("--baseline", metavar="CHECKOUT", help="another checkout (git worktree add /tmp/main main) "
                                                               "whose add-on runs alternately with this one's")
    add_record_options(parser)
    parser.add_argument("--profile", type=int, metavar="LINES", help="instead: cProfile of one first run, the "
                                                                     "LINES functions of most cumulative time")
    parser.add_argument("--session", nargs=3, metavar=("CHECKOUT", "PROBE", "COUNTS"), help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.session:
        checkout, probe, counts = arguments.session
        return session(checkout, probe, [int(count) for count in counts.split(",") if count], arguments.profile)
    probe = benchmark_probe(arguments.probes, arguments.format)
    if arguments.profile:
        return subprocess.run([sys.executable, __file__, "--session", REPO, probe, "", "--profile",
                               str(arguments.profile)], check=True).returncode
    loads = load_before_runs(arguments)
    checkouts = {"this checkout": REPO}
    if arguments.baseline:
        checkouts["--baseline"] = os.path.abspath(arguments.baseline)
    results = {name: [] for name in checkouts}
    for _ in range(arguments.repeats):
        for name, checkout in checkouts.items():
            results[name].append(run_session(checkout, probe, arguments.counts))
        loads.append(load_average())
    report = "\n".join([f"{time.strftime('%Y-%m-%d %H:%M')}. {machine_report(loads)}",
                        f"\nCreate Lights on {os.path.basename(probe)} ({WIDTH}x{WIDTH // 2}, Grace Cathedral "
                        f"upsampled); median of {arguments.repeats} fresh processes; seconds",
                        table(results, arguments.counts)])
    print(report)
    if arguments.record:
        record(arguments.record, report, loads, arguments.force)


def table(results, counts):
    head = (["checkout", "process s", f"first run ({FIRST_COUNT}) s"] + [f"rerun {count} s" for count in counts]
            + ["peak MB", "kept MB"])
    rows = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, sessions in results.items():
        def median(key):
            return statistics.median(entry[key] for entry in sessions)

        reruns = [statistics.median(entry["reruns"][str(count)] for entry in sessions) for count in counts]
        rows.append(f"| {name} | {median('process'):.2f} | {median('first'):.2f} | "
                    + " | ".join(f"{seconds:.2f}" for seconds in reruns)
                    + f" | {median('peak_mb'):.0f} | {median('kept_mb'):.0f} |")
    return "\n".join(rows)


def run_session(checkout, probe, counts):
    """One fresh process's figures: its wall time and peak resident MB beside the session's own report."""
    from bench_end_to_end import timed  # not in a session: it imports this checkout's add-on

    with tempfile.TemporaryDirectory() as scratch:
        report_path = os.path.join(scratch, "report.json")
        command = [sys.executable, os.path.abspath(__file__), "--session", checkout, probe,
                   ",".join(str(count) for count in counts)]
        seconds, peak_mb = timed(command, cwd=checkout, env=dict(os.environ, BENCHMARK_REPORT=report_path))
        with open(report_path) as handle:
            report = json.load(handle)
    return dict(report, process=seconds, peak_mb=peak_mb)


def session(checkout, probe, counts, profile_lines=None):
    """In this process: bpy, the add-on of ``checkout``, a world lit by ``probe``; the first run with
    FIRST_COUNT lights, then one rerun with each of ``counts``. Writes its report to $BENCHMARK_REPORT,
    or with ``profile_lines`` prints the first run's profile."""
    sys.path.insert(0, checkout)
    import bpy

    world_lit_by(probe)
    if profile_lines:
        import cProfile
        import pstats

        profiler = cProfile.Profile()
        profiler.runcall(create_lights, bpy, FIRST_COUNT)
        pstats.Stats(profiler).sort_stats("cumulative").print_stats(profile_lines)
        return
    first = create_lights(bpy, FIRST_COUNT)
    reruns = {str(count): create_lights(bpy, count) for count in counts}
    try:
        from addon.blender.world_cache import kept_megabytes
    except ImportError:  # a checkout from before the add-on kept its world
        kept = 0.0
    else:
        kept = kept_megabytes()
    with open(os.environ["BENCHMARK_REPORT"], "w") as handle:
        json.dump({"first": first, "reruns": reruns, "kept_mb": kept}, handle)


def create_lights(bpy, count):
    """Seconds of one Create Lights with ``count`` lights."""
    started = time.perf_counter()
    if bpy.ops.world.median_cut_lights(count=count) != {"FINISHED"}:
        sys.exit("Create Lights failed")
    return time.perf_counter() - started


def benchmark_probe(folder, fmt):
    """``folder``/grace_8192.FMT, made by bench_end_to_end's probe writer in a process of its own (so
    that this one, whose children's peak memory counts its pages, stays small)."""
    path = os.path.join(folder, f"grace_{WIDTH}.{fmt}")
    if not os.path.exists(path):
        os.makedirs(folder, exist_ok=True)
        subprocess.run([sys.executable, os.path.join(BENCHMARKS, "bench_end_to_end.py"), "--worker", "probe",
                        path, str(WIDTH), fmt], check=True)
    return path


if __name__ == "__main__":
    main()
