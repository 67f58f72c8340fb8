"""Comparisons on a Dask cluster: the default comparison at a tiny size on --workers 2 against a
sequential run, a worker killed in the middle of a render, and the refusals (mixed Blenders, an
unreachable scheduler, a Python without dask); and the one-variant render command."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.exr_files import write_exr

from .conftest import COMPARE, REPO, SCENE, run_compare
from .test_runner import identity, load

pytest.importorskip("distributed")

TIMINGS = {"render_seconds", "setup_seconds", "cluster"}  # what may differ between two runs of one variant
# Blender's stamps of when and how long, and of the .blend it opened (a worker opens its own copy)
STAMPS = re.compile(r"^(Date|RenderTime|cycles\..*_time|File)$")


def exr_contents(path):
    """(shape, pixels' bytes, header without Blender's time and file stamps) of an EXR."""
    import OpenEXR

    with OpenEXR.File(str(path)) as exr:
        pixels = exr.channels()["RGB"].pixels
        header = {name: str(value) for name, value in exr.header().items() if not STAMPS.match(name)}
    assert pixels.dtype == np.float32
    return pixels.shape, pixels.tobytes(), header


@pytest.fixture(scope="module")
def tiny_probes(tmp_path_factory):
    """A 32x16 sky with a sun and a grey one."""
    pytest.importorskip("bpy")
    folder = tmp_path_factory.mktemp("probes")
    sky = np.full((16, 32, 3), 0.3)
    sky[3, 9] = 300.0
    return [write_exr(folder / "sun.exr", sky), write_exr(folder / "grey.exr", np.full((16, 32, 3), 0.5))]


def grey_256_light_list(out, probes):
    """Where the grey probe's 256-lamp light list goes in ``out``. A folder made there fails that render as no
    check before the run can foresee: where a sequential render writes it, and where the client stores a worker's."""
    from addon.comparison.model import Variant, output_stem, probe_labels

    variant = Variant(probes[1], "CYCLES", "lamps", 256, 16, "median-cut", False, "hard", None, "world")
    return os.path.join(out, output_stem(variant, probe_labels(probes)[probes[1]]) + ".json")


@pytest.fixture(scope="module")
def default_runs(tiny_probes, tmp_path_factory):
    """The default comparison (counts, samples, reference) at 5 %, sequential and on --workers 2, both at
    once (each spends most of a render's time in Blender's single-threaded scene sync)."""
    arguments = ["--hdri", *tiny_probes, "--resolution-percent", 5, "--scene", SCENE]
    started = {}
    for name, extra in (("sequential", []), ("workers", ["--workers", 2])):
        out = tmp_path_factory.mktemp(name)
        os.makedirs(grey_256_light_list(out, tiny_probes))
        started[name] = out, subprocess.Popen([sys.executable, COMPARE, *map(str, arguments), "--out", str(out),
                                               *map(str, extra)], cwd=REPO, stdout=subprocess.DEVNULL,
                                              stderr=subprocess.PIPE, text=True)
    runs = {}
    for name, (out, process) in started.items():
        stderr = process.communicate(timeout=600)[1]
        assert process.returncode == 1, stderr  # the grey probe's 256 lamps fail, in both
        runs[name] = (out, stderr, load(out))
    return runs


def test_workers_2_give_the_sequential_runs_exrs_bit_for_bit_and_its_entries(default_runs, tiny_probes):
    """Cycles' pixels do not depend on its thread count (1 per worker here, all cores sequentially); the
    files differ only in Blender's Date, render-time and File stamps."""
    (sequential_out, _, sequential), (workers_out, stderr, workers) = default_runs["sequential"], default_runs["workers"]
    assert len(sequential["renders"]) == len(workers["renders"]) == 18
    assert [identity(e) for e in workers["renders"]] == [identity(e) for e in sequential["renders"]]
    for ours, theirs in zip(workers["renders"], sequential["renders"]):
        if theirs["error"]:  # the same failure, of a path in its own --out
            blocked = grey_256_light_list(sequential_out, tiny_probes)
            assert theirs["error"] == f"IsADirectoryError: [Errno 21] Is a directory: '{blocked}'"
            ours = {**ours, "error": ours["error"].replace(str(workers_out), str(sequential_out))}
        assert {k: v for k, v in ours.items() if k not in TIMINGS} == {k: v for k, v in theirs.items()
                                                                        if k not in TIMINGS}
        if theirs["error"]:
            assert not os.path.exists(grey_256_light_list(workers_out, tiny_probes)[:-len("json")] + "exr")
            continue
        assert exr_contents(workers_out / ours["exr"]) == exr_contents(sequential_out / theirs["exr"])
        if theirs["lights"]:
            assert (workers_out / ours["lights"]).read_bytes() == (sequential_out / theirs["lights"]).read_bytes()
        assert ours["cluster"]["threads"] == max(1, len(os.sched_getaffinity(0)) // 2)
        assert ours["cluster"]["task_seconds"] >= ours["render_seconds"] > 0
    assert [p["path"] for p in workers["probes"]] == [p["path"] for p in sequential["probes"]]
    lines = [line for line in stderr.splitlines() if re.match(r"\[\d+/18\] ", line)]
    assert len(lines) == 18 and all("left)" in line for line in lines)
    assert "on 2 Dask worker(s) (a local cluster) with Blender" in stderr
    import bpy

    assert workers["settings"]["blender"] == sequential["settings"]["blender"] == bpy.app.version_string
    assert workers["settings"]["cluster"]["workers"] == 2


def test_the_render_command_makes_one_variant_as_the_runner_does(default_runs, tiny_probes, tmp_path):
    sequential_out, _, sequential = default_runs["sequential"]
    entry = next(e for e in sequential["renders"] if e["method"] == "lamps" and e["count"] == 16
                 and e["probe"] == tiny_probes[0])
    result = subprocess.run([sys.executable, COMPARE, "render", "--scene", SCENE, "--hdri", tiny_probes[0],
                             "--method", "lamps", "--count", "16", "--samples", "16", "--resolution-percent", "5",
                             "--threads", "1", "--label", os.path.basename(os.path.dirname(entry["exr"])),
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert result.returncode == 0, result.stderr
    assert exr_contents(tmp_path / entry["exr"]) == exr_contents(sequential_out / entry["exr"])
    assert (tmp_path / entry["lights"]).read_bytes() == (sequential_out / entry["lights"]).read_bytes()
    made = json.loads((tmp_path / (entry["exr"][:-len(".exr")] + ".entry.json")).read_text())
    assert {k: v for k, v in made.items() if k not in TIMINGS} == {
        **{k: v for k, v in entry.items() if k not in TIMINGS},
        **{name: None for name in ("image", "error_image", "rmse", "rel_mse", "rel_mse_trimmed", "mean_bias",
                                   "flip", "irradiance_error")}}
    refused = subprocess.run([sys.executable, COMPARE, "render", "--scene", SCENE, "--hdri", tiny_probes[0],
                              "--method", "lamps", "--samples", "4", "--out", str(tmp_path)],
                             capture_output=True, text=True, timeout=60, cwd=REPO)
    assert refused.returncode == 2
    assert refused.stderr.strip() == "compare render: error: --count: lamps need a count"


def executing_renders(dask_worker):
    """Runs on a worker: the render tasks it is executing now."""
    return [key for key in map(str, (task.key for task in dask_worker.state.executing)) if key.startswith("render-")]


def test_a_worker_killed_mid_render_costs_nothing_and_duplicates_nothing(tiny_probes, tmp_path):
    import psutil
    from distributed import Client, LocalCluster

    out = tmp_path / "out"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        process = subprocess.Popen(
            [sys.executable, COMPARE, "--scheduler", cluster.scheduler_address, "--hdri", tiny_probes[0],
             "--counts", "4", "16", "64", "--world-samples", "4", "16", "64", "--reference-samples", "2048",
             "--resolution-percent", "5", "--scene", SCENE, "--out", str(out)],
            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        killed = None
        deadline = time.monotonic() + 300
        while killed is None and time.monotonic() < deadline and process.poll() is None:
            busy = {address: keys for address, keys in client.run(executing_renders).items() if keys}
            time.sleep(0.5)
            still = client.run(executing_renders)
            for address, keys in busy.items():
                if still.get(address) == keys:  # the same render half a second on: in the middle of it
                    pid = client.run(os.getpid, workers=[address])[address]
                    children = psutil.Process(pid).children(recursive=True)
                    os.kill(pid, signal.SIGKILL)
                    killed = (address, keys[0], children)
                    break
        stderr = process.communicate(timeout=600)[1]
        assert killed is not None, "no render was seen in progress"
        assert process.returncode == 0, stderr
        address, key, children = killed
        assert address not in client.scheduler_info()["workers"]
    assert children, "the worker had no render process"
    psutil.wait_procs(children, timeout=10)
    assert not any(child.is_running() and child.status() != psutil.STATUS_ZOMBIE for child in children)
    renders = load(out)["renders"]
    assert len(renders) == 7 and len({identity(e) for e in renders}) == 7
    assert all(e["error"] is None and (out / e["exr"]).is_file() for e in renders)
    stem = key[len("render-"):].rsplit("-", 1)[0]  # render-<label>-<file stem>-<token>
    (made_again,) = [e for e in renders if stem.endswith(os.path.basename(e["exr"])[:-len(".exr")])]
    assert made_again["cluster"]["worker"] != address
    progress = [line for line in stderr.splitlines() if re.match(r"\[\d+/7\] ", line)]
    assert len(progress) == 7, stderr


def other_environment():
    """The python of the other Blender's environment (.venv-lts beside .venv), or skip."""
    this = os.path.basename(os.path.dirname(os.path.dirname(sys.executable)))
    other = os.path.join(REPO, ".venv-lts" if this == ".venv" else ".venv", "bin", "python")
    if not os.path.isfile(other) or subprocess.run([other, "-c", "import distributed, bpy"],
                                                   capture_output=True).returncode:
        if os.environ.get("CI"):
            pytest.fail(f"{other} with bpy and distributed is needed (./setup.sh --lts)")
        pytest.skip(f"no {other} with bpy and distributed")
    return other


def test_workers_of_two_blenders_are_refused_in_one_line(tiny_probes, tmp_path):
    other = other_environment()
    scheduler_file = tmp_path / "scheduler.json"
    environment = {**os.environ, "PYTHONPATH": REPO}
    started = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                 "--port", "0", "--no-dashboard", "--scheduler-file", str(scheduler_file)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment, cwd=REPO)]
    try:
        while not scheduler_file.is_file():
            time.sleep(0.2)
        for python in (sys.executable, other):
            started.append(subprocess.Popen([python, "-m", "distributed.cli.dask_worker", "--scheduler-file",
                                             str(scheduler_file), "--nthreads", "1", "--no-dashboard"],
                                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment,
                                            cwd=REPO))
        address = json.loads(scheduler_file.read_text())["address"]
        from distributed import Client

        with Client(address) as client:
            client.wait_for_workers(2, timeout=120)
        result = run_compare("--scheduler", address, "--hdri", tiny_probes[0], "--counts", 4, "--world-samples", 4,
                             "--reference-samples", 4, "--resolution-percent", 5, "--scene", SCENE,
                             "--out", tmp_path / "out")
    finally:
        for process in reversed(started):
            process.terminate()
            process.wait(timeout=60)
    assert result.returncode == 2
    versions = subprocess.run([other, "-c", "import bpy; print(bpy.app.version_string)"], capture_output=True,
                              text=True).stdout.strip()
    import bpy

    assert re.fullmatch(r"compare: error: the workers run different Blender versions \((.+?) on tcp://\S+; "
                        r"(.+?) on tcp://\S+\); start every worker and this client from one environment and "
                        r"checkout", result.stderr.strip().splitlines()[-1])
    assert all(f"{version} on tcp://" in result.stderr for version in (versions, bpy.app.version_string))
    assert versions != bpy.app.version_string
    assert not (tmp_path / "out" / "results.json").exists()


def test_an_unreachable_scheduler_is_one_line_and_exit_2(tiny_probes, tmp_path):
    result = subprocess.run(
        [sys.executable, COMPARE, "--scheduler", "tcp://127.0.0.1:9", "--hdri", tiny_probes[0], "--counts", "4",
         "--scene", SCENE, "--out", str(tmp_path)], capture_output=True, text=True, timeout=120, cwd=REPO,
        env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"})
    assert result.returncode == 2
    assert re.fullmatch(r"compare: error: cannot reach the Dask scheduler at tcp://127\.0\.0\.1:9 \(.+\); start it "
                        r"with 'dask scheduler' or check --scheduler", result.stderr.strip().splitlines()[-1])
    assert len([line for line in result.stderr.splitlines() if "error" in line.lower()]) == 1, result.stderr


@pytest.mark.parametrize("address", ["foo:bar", "farm", "nope://farm:8786"])
def test_a_malformed_scheduler_address_is_one_line_and_the_end(tiny_probes, tmp_path, address):
    """A Client refused for its address used to wait 60 s for its event loop on the way out, then print
    "Exception ignored in Client.__del__" and a TimeoutError."""
    started = time.monotonic()
    result = subprocess.run(
        [sys.executable, COMPARE, "--scheduler", address, "--hdri", tiny_probes[0], "--counts", "4", "--scene", SCENE,
         "--out", str(tmp_path)], capture_output=True, text=True, timeout=50, cwd=REPO)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert re.fullmatch(rf"compare: error: cannot reach the Dask scheduler at {re.escape(address)} \(.+\); start it "
                        r"with 'dask scheduler' or check --scheduler", lines[-1])
    assert not [line for line in lines if "Exception" in line or "Traceback" in line], result.stderr
    assert time.monotonic() - started < 30


def test_without_dask_the_cluster_options_are_one_line_and_the_sequential_path_never_imports_it(tiny_probes,
                                                                                                 tmp_path):
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text('import sys\nsys.modules["dask"] = sys.modules["distributed"] = None\n')
    environment = {**os.environ, "PYTHONPATH": str(hide)}
    result = subprocess.run([sys.executable, COMPARE, "--workers", "2", "--hdri", tiny_probes[0], "--scene", SCENE,
                             "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120, cwd=REPO,
                            env=environment)
    assert result.returncode == 2
    assert re.fullmatch(r"compare: error: --workers needs the dask and distributed packages, which this Python "
                        r"\(.+\) lacks \(dask and distributed\): install them \(pip install dask distributed\) or "
                        r"leave --workers out", result.stderr.strip())
    imported = subprocess.run(
        [sys.executable, "-c", "import sys; sys.path.insert(0, '.'); import addon.comparison.runner, addon.cli, "
                               "addon.extract_many; from addon.comparison.options import parse_options; "
                               f"parse_options(['--hdri', {tiny_probes[0]!r}, '--out', {str(tmp_path)!r}]); "
                               "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))"],
        capture_output=True, text=True, timeout=120, cwd=REPO)
    assert imported.returncode == 0, imported.stderr
    assert imported.stdout.strip().splitlines()[-1] == "[]"
