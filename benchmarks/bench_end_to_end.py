"""End-to-end time and peak memory of the command line and the add-on's operator, on 4K,
8K and 16K .hdr and .exr probes, with the time of each stage, and optionally against a
peer program (thefranke/mediancut, C++ with stb_image) run alternately on the same .hdr.

    .venv/bin/python benchmarks/bench_end_to_end.py                       # 4K and 8K, CLI and operator
    .venv/bin/python benchmarks/bench_end_to_end.py --sizes 16384 --repeats 1
    .venv/bin/python benchmarks/bench_end_to_end.py --sizes 8192 --peer /path/to/mediancut --repeats 5
    .venv/bin/python benchmarks/bench_end_to_end.py --sizes 8192 --peer /path/to/mediancut --record out/speed.md

The probes are Debevec's Grace Cathedral (../shared/hdri, else Blender's bundled forest)
upsampled bilinearly to each width and written once to out/benchmark-probes/ (.hdr by
OpenImageIO, run-length encoded; .exr by OpenEXR, half, ZIP). Every measurement is a
fresh process: "end to end" is its wall time (for the operator: the first run of the
operator, without Blender's start) and "peak MB" its peak resident memory (the whole
process: Python, NumPy, Blender for the operator). Runs of the CLI, the
operator and the peer alternate, and the best of --repeats is shown, so that a busy
machine slows all of them alike. Stage times come from one extra process per probe that
times each step of the same path in turn.

Beside the figures stand the CPU's model and cores, the 1-minute load average before the runs
and after each round of them, and the cores other programs used during the runs (benchmarks/
machine.py). Above a load of 1 before the runs, or with other programs above 0.25 cores, the report
says the figures are not comparable (a busy machine slows our threads and a single-threaded peer
differently), and --record, which writes the report to a file as well, refuses to write it unless
--force.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from machine import add_record_options, load_average, load_before_runs, machine_report, record  # noqa: E402
from probe_world import world_lit_by  # noqa: E402

PROBES = os.path.join(REPO, "out", "benchmark-probes")
SOURCE = os.path.join(os.path.dirname(REPO), "shared", "hdri", "debevec_latlong", "grace_probe_latlong.hdr")
ROWS_PER_BAND = 256


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[4096, 8192], help="probe widths (height = width/2)")
    parser.add_argument("--formats", nargs="+", default=["hdr", "exr"], choices=["hdr", "exr"])
    parser.add_argument("--methods", nargs="+", default=["median-cut"], choices=["median-cut", "variance"])
    parser.add_argument("--count", type=int, default=256, help="lights (default 256, as the peer makes)")
    parser.add_argument("--repeats", type=int, default=3, help="alternated runs of each; the best is shown")
    parser.add_argument("--no-operator", action="store_true", help="only the command line")
    parser.add_argument("--peer", metavar="PROGRAM", help="a peer program taking the .hdr path (run in a "
                                                           "scratch folder: thefranke/mediancut writes test.bmp)")
    parser.add_argument("--baseline", metavar="CHECKOUT", help="another checkout (git worktree add /tmp/main main) "
                                                               "whose command line runs alternately with this one's")
    add_record_options(parser)
    parser.add_argument("--worker", nargs=4, metavar=("KIND", "PROBE", "COUNT", "METHOD"), help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.worker:
        return worker(*arguments.worker)
    if arguments.peer and not (os.path.isfile(arguments.peer) and os.access(arguments.peer, os.X_OK)):
        parser.error(f"--peer {arguments.peer}: not an executable program")
    loads = load_before_runs(arguments)
    rows, stage_rows = [], []
    for size in arguments.sizes:
        probes = {fmt: benchmark_probe(size, fmt) for fmt in arguments.formats}
        clis = ["CLI"] + (["CLI of --baseline"] if arguments.baseline else [])
        cases = [(cli, fmt, method) for fmt in probes for method in arguments.methods for cli in clis]
        if not arguments.no_operator:
            cases += [("operator", fmt, method) for fmt in probes for method in arguments.methods]
        if arguments.peer and "hdr" in probes:
            cases.append(("peer", "hdr", "median-cut"))
        best = {case: (float("inf"), 0, None) for case in cases}
        for _ in range(arguments.repeats):
            for case in cases:
                kind, fmt, method = case
                seconds, peak_mb, report = run_case(kind, probes[fmt], arguments.count, method, arguments)
                if seconds < best[case][0]:
                    best[case] = (seconds, peak_mb, report)
            loads.append(load_average())
        peer_seconds = best.get(("peer", "hdr", "median-cut"), (None,))[0]
        image_mb = size * (size // 2) * 12 / 2**20
        for (kind, fmt, method), (seconds, peak_mb, report) in best.items():
            ratio = f"{seconds / peer_seconds:.2f}" if peer_seconds and kind != "peer" else ""
            second = f"{report['second']:.2f}" if report and "second" in report else ""
            rows.append(f"| {size}x{size // 2} | .{fmt} | {kind} | {method} | {seconds:.2f} | {second} | "
                        f"{peak_mb:.0f} | {peak_mb / image_mb:.2f} | {ratio} |")
        for fmt, probe in probes.items():
            for method in arguments.methods:
                stages = run_worker("stages", probe, arguments.count, method)[2]
                stage_rows.append(f"| {size}x{size // 2} | .{fmt} | {method} | "
                                  + " | ".join(f"{stages[name]:.2f}" for name in STAGES) + " |")
        print(f"done {size}", file=sys.stderr, flush=True)
    loads.append(load_average())
    report = "\n".join([
        f"{time.strftime('%Y-%m-%d %H:%M')}. {machine_report(loads)}",
        f"\n{arguments.count} lights; best of {arguments.repeats} alternated runs; seconds of the whole process "
        "(of its first run, for the operator) and its peak resident MB; 'second run' is the operator's next run "
        "in the same Blender session",
        "\n| probe | file | program | method | end to end s | second run s | peak MB | peak / float32 image | "
        "/ peer |\n|---|---|---|---|---|---|---|---|---|", *rows,
        "\nStages of the command line's path, seconds (one process per probe):\n",
        "| probe | file | method | " + " | ".join(STAGES) + " |\n|---|---|---|" + "---|" * len(STAGES), *stage_rows])
    print(report)
    if arguments.record:
        record(arguments.record, report, loads, arguments.force)


STAGES = ("read", "validate", "energy map", "cut", "lights and irradiance cells", "irradiance error", "sha256")


def run_case(kind, probe, count, method, arguments):
    if kind == "peer":
        with tempfile.TemporaryDirectory() as scratch:
            return timed([arguments.peer, probe], cwd=scratch) + (None,)
    if kind.startswith("CLI"):
        with tempfile.TemporaryDirectory() as scratch:
            command = [sys.executable, "-m", "addon", "extract", probe, "-n", str(count), "--method", method,
                       "-o", os.path.join(scratch, "lights.json")]
            return timed(command, cwd=arguments.baseline if kind == "CLI of --baseline" else REPO) + (None,)
    _, peak_mb, report = run_worker("operator", probe, count, method)
    return report["first"], peak_mb, report


def run_worker(kind, probe, count, method):
    """(wall seconds, peak MB, the worker's JSON report) of this file run as a worker."""
    with tempfile.TemporaryDirectory() as scratch:
        report_path = os.path.join(scratch, "report.json")
        command = [sys.executable, os.path.abspath(__file__), "--worker", kind, probe, str(count), method]
        seconds, peak_mb = timed(command, cwd=REPO, env=dict(os.environ, BENCHMARK_REPORT=report_path))
        with open(report_path) as handle:
            return seconds, peak_mb, json.load(handle)


def timed(command, cwd, env=None):
    """Wall seconds and peak resident MB of one process."""
    started = time.perf_counter()
    process = subprocess.Popen(command, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    process.returncode = os.waitstatus_to_exitcode(status)
    error = process.stderr.read().decode(errors="replace")
    process.stderr.close()
    if process.returncode != 0:
        sys.exit(f"{' '.join(command)} failed ({process.returncode}): {error.strip()[-500:]}")
    return seconds, usage.ru_maxrss / 1024


def worker(kind, probe, count, method):
    """One measurement in a process of its own; for "probe", write the probe ``probe`` of
    width ``count`` and format ``method``."""
    if kind == "probe":
        return write_benchmark_probe(probe, int(count), method)
    count = int(count)
    report = operator_report(probe, count, method) if kind == "operator" else stage_report(probe, count, method)
    with open(os.environ["BENCHMARK_REPORT"], "w") as handle:
        json.dump(report, handle)


def stage_report(probe, count, method):
    """Seconds of each step of the command line's path, in turn, in this process."""
    import numpy as np

    from addon.core.energy import EnergyMap
    from addon.core.extract import METHODS
    from addon.core.irradiance import CoarseCells, ProbeIrradiance, irradiance_error
    from addon.core.lights import LightSet, region_lights
    from addon.core.probe import prepare_radiance
    from addon.core.probe_file import file_sha256, read_probe_pixels

    clock, seconds = time.perf_counter(), {}

    def lap(name):
        nonlocal clock
        now = time.perf_counter()
        seconds[name], clock = now - clock, now

    pixels = read_probe_pixels(probe)
    lap("read")
    radiance = prepare_radiance(pixels)
    del pixels
    lap("validate")
    energy_map = EnergyMap(radiance)
    lap("energy map")
    regions = METHODS[method].regions(energy_map, count)
    del energy_map
    lap("cut")
    cells = CoarseCells(*radiance.shape[:2])
    lights = region_lights(radiance, regions, np.eye(3), irradiance_cells=cells)
    lap("lights and irradiance cells")
    light_set = LightSet(lights, radiance.shape[1], radiance.shape[0], method, 1.0, (0.0, 0.0, 0.0))
    irradiance_error(ProbeIrradiance(cells=cells), light_set)
    lap("irradiance error")
    file_sha256(probe)
    lap("sha256")
    return seconds


def operator_report(probe, count, method):
    """The operator's first and second run on a world lit by ``probe``, in this Blender session."""
    import bpy

    world_lit_by(probe)
    runs = []
    for _ in range(2):
        started = time.perf_counter()
        if bpy.ops.world.median_cut_lights(count=count, method=method) != {"FINISHED"}:
            sys.exit("the operator failed")
        runs.append(time.perf_counter() - started)
    return {"first": runs[0], "second": runs[1]}


def benchmark_probe(width, fmt):
    """out/benchmark-probes/grace_WIDTH.FMT, made on first use by a process of its own: a
    child's peak resident memory counts what it had before exec, its parent's pages, so
    this process stays small."""
    path = os.path.join(PROBES, f"grace_{width}.{fmt}")
    if not os.path.exists(path):
        os.makedirs(PROBES, exist_ok=True)
        subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", "probe", path, str(width), fmt],
                       check=True)
    return path


def write_benchmark_probe(path, width, fmt):
    import numpy as np

    from addon.extract import bundled_probe
    from addon.core.probe import prepare_radiance
    from addon.core.probe_file import read_probe_pixels

    source = prepare_radiance(read_probe_pixels(SOURCE if os.path.exists(SOURCE) else bundled_probe("forest")))
    image = upsampled(source, width)
    partial = path + ".partial"
    if fmt == "hdr":
        import OpenImageIO

        output = OpenImageIO.ImageOutput.create("hdr")
        output.open(partial, OpenImageIO.ImageSpec(image.shape[1], image.shape[0], 3, "float"))
        output.write_image(image)
        output.close()
    else:
        import OpenEXR

        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": image.astype(np.float16)}) as exr:
            exr.write(partial)
    shutil.move(partial, path)


def upsampled(source, width):
    """``source`` resized to width x width/2 by bilinear interpolation, a band of rows at a time."""
    import numpy as np

    height = width // 2

    def taps(count, size):
        position = np.clip((np.arange(size) + 0.5) * count / size - 0.5, 0, count - 1)
        low = np.floor(position).astype(np.int64)
        high = np.minimum(low + 1, count - 1)
        return low, high, (position - low).astype(np.float32)

    row_low, row_high, row_t = taps(source.shape[0], height)
    column_low, column_high, column_t = taps(source.shape[1], width)
    image = np.empty((height, width, 3), np.float32)
    for start in range(0, height, ROWS_PER_BAND):
        rows = slice(start, start + ROWS_PER_BAND)
        t = row_t[rows, None, None]
        band = source[row_low[rows]] * (1 - t) + source[row_high[rows]] * t
        u = column_t[None, :, None]
        image[rows] = band[:, column_low] * (1 - u) + band[:, column_high] * u
    return image


if __name__ == "__main__":
    main()
