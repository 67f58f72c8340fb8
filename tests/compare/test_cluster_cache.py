"""The workers' input cache (cluster.local_copy): a copy is trusted for its content, not its size; the
cache's folders are the user's own and closed to others; two processes may fill it at once; a copy is
hashed once per process. Called directly, then once through extract-many on a local Dask cluster."""

import hashlib
import logging
import multiprocessing
import os
import socket
import stat
import subprocess
import sys

import numpy as np
import pytest

from addon import cluster
from addon.extract_many import build_parser, extract_task, settings_of
from tests.conftest import REPO
from tests.exr_files import write_exr

DATA = bytes(range(256)) * 64
SHA256 = hashlib.sha256(DATA).hexdigest()
FOLDERS = ("median-cut-lights", "median-cut-lights/inputs", f"median-cut-lights/inputs/{SHA256}")


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    """An empty $XDG_CACHE_HOME, and a process that has verified no copy yet."""
    home = tmp_path / "cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    monkeypatch.setattr(cluster, "_verified", {}, raising=False)
    return home


def private_folders(home, *relative):
    """Make ``home``'s folders ``relative`` (each below the one before) as a worker would, mode 0700."""
    for name in relative:
        (home / name).mkdir(parents=True, exist_ok=True)
        (home / name).chmod(0o700)


def copy_path(home, sha256=SHA256, name="sky.exr"):
    return home / "median-cut-lights" / "inputs" / sha256 / name


def refusal(folder, why, remedy="remove it or ", what="the input cache folder"):
    return (f"{what} {folder} on {socket.gethostname()} {why}; {remedy}set XDG_CACHE_HOME on that worker to a folder "
            "of its user's own")


def warnings_of(caplog):
    return [record.getMessage() for record in caplog.records if record.levelno == logging.WARNING]


def test_a_planted_copy_of_the_same_size_is_replaced_by_the_shipped_bytes(cache_home, caplog):
    private_folders(cache_home, *FOLDERS)
    planted = copy_path(cache_home)
    planted.write_bytes(b"x" * len(DATA))
    path = cluster.local_copy("sky.exr", SHA256, DATA)
    assert path == str(planted) and planted.read_bytes() == DATA
    assert warnings_of(caplog) == [f"{planted} on {socket.gethostname()} was not the input file of its hash (other "
                                   "contents); written again from the bytes the cluster sent"]


@pytest.mark.parametrize("planted", ["link", "fifo", "hard link"])
def test_a_planted_link_or_fifo_is_replaced_not_written_through(cache_home, tmp_path, caplog, planted):
    private_folders(cache_home, *FOLDERS)
    path = copy_path(cache_home)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.write_bytes(DATA)
    if planted == "link":
        path.symlink_to(elsewhere)
    elif planted == "fifo":
        os.mkfifo(path)
    else:
        os.link(elsewhere, path)
    assert cluster.local_copy("sky.exr", SHA256, DATA) == str(path)
    assert stat.S_ISREG(path.lstat().st_mode) and path.lstat().st_nlink == 1 and path.read_bytes() == DATA
    assert elsewhere.read_bytes() == DATA and elsewhere.stat().st_nlink == 1
    (warning,) = warnings_of(caplog)
    assert f"{path} on {socket.gethostname()} was not the input file of its hash (" in warning


@pytest.mark.parametrize("level", range(len(FOLDERS)))
def test_a_cache_folder_of_another_user_is_refused_in_one_line(cache_home, monkeypatch, level):
    """We run as root, which owns whatever it makes: os.lstat tells of another owner instead."""
    private_folders(cache_home, *FOLDERS)
    foreign = cache_home / FOLDERS[level]
    real_lstat = os.lstat

    def lstat(path, *arguments, **keywords):
        found = real_lstat(path, *arguments, **keywords)
        if os.fspath(path) == str(foreign):
            return os.stat_result(found[:4] + (os.getuid() + 4242,) + found[5:10])
        return found

    monkeypatch.setattr(os, "lstat", lstat)
    with pytest.raises(cluster.InputCacheError) as refused:
        cluster.local_copy("sky.exr", SHA256, DATA)
    assert str(refused.value) == refusal(foreign, f"belongs to another user (uid {os.getuid() + 4242}, this worker "
                                                  f"runs as {os.getuid()})")
    assert not copy_path(cache_home).exists()


@pytest.mark.parametrize("level", range(len(FOLDERS)))
def test_a_cache_folder_reached_through_a_symbolic_link_is_refused(cache_home, tmp_path, level):
    cache_home.mkdir()
    private_folders(cache_home, *FOLDERS[:level])
    target = tmp_path / "someone-elses"
    target.mkdir(mode=0o700)
    (cache_home / FOLDERS[level]).symlink_to(target)
    with pytest.raises(cluster.InputCacheError) as refused:
        cluster.local_copy("sky.exr", SHA256, DATA)
    assert str(refused.value) == refusal(cache_home / FOLDERS[level], "is a symbolic link")
    assert list(target.iterdir()) == []


def test_the_cache_home_itself_may_be_a_link_to_a_scratch_disk(tmp_path, monkeypatch):
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    (tmp_path / "home-cache").symlink_to(scratch)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "home-cache"))
    monkeypatch.setattr(cluster, "_verified", {}, raising=False)
    path = cluster.local_copy("sky.exr", SHA256, DATA)
    assert path == str(copy_path(scratch)) and copy_path(scratch).read_bytes() == DATA


def test_a_cache_folder_open_to_others_is_made_private(cache_home, caplog):
    private_folders(cache_home, *FOLDERS)
    for name, mode in zip(FOLDERS, (0o777, 0o750, 0o705)):
        (cache_home / name).chmod(mode)
    cluster.local_copy("sky.exr", SHA256, DATA)
    assert [stat.S_IMODE((cache_home / name).stat().st_mode) for name in FOLDERS] == [0o700] * 3
    assert warnings_of(caplog) == [f"the input cache folder {cache_home / name} on {socket.gethostname()} was open to "
                                   f"other users ({mode}); made private (0700)"
                                   for name, mode in zip(FOLDERS, ("drwxrwxrwx", "drwxr-x---", "drwx---r-x"))]


def test_a_cache_home_anyone_may_write_to_is_refused_unless_sticky(cache_home):
    cache_home.mkdir()
    cache_home.chmod(0o777)
    with pytest.raises(cluster.InputCacheError) as refused:
        cluster.local_copy("sky.exr", SHA256, DATA)
    assert str(refused.value) == refusal(cache_home, "may be written by anyone, who could replace the cache in it",
                                         "", "the input cache's home")
    cache_home.chmod(0o1777)  # as /tmp: only an entry's owner may rename or remove it
    assert cluster.local_copy("sky.exr", SHA256, DATA) == str(copy_path(cache_home))


def test_without_a_home_folder_the_cache_is_a_private_folder_of_the_temporary_one(tmp_path, monkeypatch):
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "nonexistent"))
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path))
    monkeypatch.setattr(cluster, "_verified", {}, raising=False)
    path = cluster.local_copy("sky.exr", SHA256, DATA)
    folder = tmp_path / f"median-cut-lights-{os.getuid()}"
    assert path == str(folder / "inputs" / SHA256 / "sky.exr")
    assert stat.S_IMODE(folder.stat().st_mode) == stat.S_IMODE((folder / "inputs").stat().st_mode) == 0o700


def fill_cache(home, payloads, start, results):
    """One of the racing processes: wait for the other, then copy every payload into the cache."""
    os.environ["XDG_CACHE_HOME"] = home
    start.wait()
    found = []
    for index, payload in enumerate(payloads):
        path = cluster.local_copy(f"input-{index}.exr", hashlib.sha256(payload).hexdigest(), payload)
        with open(path, "rb") as stream:
            found.append((path, hashlib.sha256(stream.read()).hexdigest()))
    results.put(found)


def test_two_processes_filling_the_cache_at_once_both_end_with_a_verified_copy(cache_home):
    payloads = [np.random.default_rng(seed).bytes(4 << 20) for seed in range(4)]
    hashes = [hashlib.sha256(payload).hexdigest() for payload in payloads]
    expected = [(str(copy_path(cache_home, sha256, f"input-{index}.exr")), sha256)
                for index, sha256 in enumerate(hashes)]
    context = multiprocessing.get_context("spawn")
    start, results = context.Barrier(2), context.Queue()
    processes = [context.Process(target=fill_cache, args=(str(cache_home), payloads, start, results))
                 for _ in range(2)]
    for process in processes:
        process.start()
    found = [results.get(timeout=120) for _ in processes]
    for process in processes:
        process.join(timeout=60)
        assert process.exitcode == 0
    assert found == [expected, expected]
    assert sorted(os.listdir(cache_home / "median-cut-lights" / "inputs")) == sorted(hashes)
    assert all(os.listdir(cache_home / "median-cut-lights" / "inputs" / sha256) == [f"input-{index}.exr"]
               for index, sha256 in enumerate(hashes))  # no temporary file left


@pytest.fixture
def hash_calls(monkeypatch):
    """The files cluster hashes, in order."""
    calls = []
    real_file_sha256 = getattr(cluster, "file_sha256", None)

    def counting(path):
        calls.append(path)
        return real_file_sha256(path)

    monkeypatch.setattr(cluster, "file_sha256", counting, raising=False)
    return calls


def test_a_copy_is_hashed_once_per_process(cache_home, monkeypatch, hash_calls):
    private_folders(cache_home, *FOLDERS)
    copy_path(cache_home).write_bytes(DATA)  # left by an earlier run
    for _ in range(3):
        assert cluster.local_copy("sky.exr", SHA256, DATA) == str(copy_path(cache_home))
    assert hash_calls == [str(copy_path(cache_home))]
    monkeypatch.setattr(cluster, "_verified", {})  # another worker process
    cluster.local_copy("sky.exr", SHA256, DATA)
    assert hash_calls == [str(copy_path(cache_home))] * 2
    other = DATA[::-1]
    for _ in range(2):  # one this process writes is never hashed
        cluster.local_copy("sky.exr", hashlib.sha256(other).hexdigest(), other)
    assert len(hash_calls) == 2


def test_a_copy_changed_after_it_was_verified_is_checked_again(cache_home, hash_calls, caplog):
    path = copy_path(cache_home)
    cluster.local_copy("sky.exr", SHA256, DATA)
    path.write_bytes(b"x" * len(DATA))
    later = path.stat().st_mtime_ns + 10 ** 9
    os.utime(path, ns=(later, later))
    assert cluster.local_copy("sky.exr", SHA256, DATA) == str(path) and path.read_bytes() == DATA
    assert hash_calls == [str(path)] and len(warnings_of(caplog)) == 1


def test_damaged_bytes_are_refused_even_beside_a_planted_copy_of_their_size(cache_home):
    private_folders(cache_home, *FOLDERS)
    copy_path(cache_home).write_bytes(b"x" * len(DATA))
    with pytest.raises(OSError, match="the bytes of sky.exr arrived damaged"):
        cluster.local_copy("sky.exr", SHA256, DATA[:-1] + b"x")
    assert copy_path(cache_home).read_bytes() == b"x" * len(DATA)


@pytest.fixture
def probe(tmp_path):
    """A small probe and extract-many's settings for it."""
    sky = np.full((16, 32, 3), 0.3)
    sky[3, 9] = 300.0
    library = tmp_path / "library"
    library.mkdir()
    path = write_exr(library / "sun.exr", sky)
    arguments = build_parser().parse_args([str(library), "-n", "4", "--out", str(tmp_path / "out")])
    with open(path, "rb") as stream:
        data = stream.read()
    return path, data, hashlib.sha256(data).hexdigest(), settings_of(arguments)


def test_extract_many_reads_the_worker_cache_repaired(cache_home, probe, caplog):
    path, data, sha256, settings = probe
    private_folders(cache_home, "median-cut-lights", "median-cut-lights/inputs", f"median-cut-lights/inputs/{sha256}")
    copy_path(cache_home, sha256, "sun.exr").write_bytes(b"\0" * len(data))
    result = extract_task("sun.exr", sha256, data, path, settings, {})
    assert "failure" not in result, result
    assert result["document"]["count"] == 4 and result["document"]["source"]["path"] == path
    assert copy_path(cache_home, sha256, "sun.exr").read_bytes() == data
    assert len(warnings_of(caplog)) == 1


def test_a_refused_cache_is_one_line_for_that_probe_or_render(cache_home, tmp_path, probe, monkeypatch):
    path, data, sha256, settings = probe
    private_folders(cache_home, "median-cut-lights")
    (tmp_path / "elsewhere").mkdir()
    (cache_home / "median-cut-lights" / "inputs").symlink_to(tmp_path / "elsewhere")
    why = refusal(cache_home / "median-cut-lights" / "inputs", "is a symbolic link")
    assert extract_task("sun.exr", sha256, data, path, settings, {}) == {"failure": why, "bad_probe": False}

    distributed = pytest.importorskip("distributed")
    from addon.comparison import distributed as on_cluster
    from addon.comparison.model import Variant

    def no_render_process():
        raise AssertionError("a render process was started")

    monkeypatch.setattr(distributed, "get_worker", lambda: type("Worker", (), {"address": "tcp://worker:1"}))
    monkeypatch.setattr(on_cluster, "render_process", no_render_process)
    scene = b"a .blend"
    job = {"variant": Variant(path, "CYCLES", "world", None, 1), "probe": ("sun.exr", sha256), "threads": {},
           "scene": ("scene.blend", hashlib.sha256(scene).hexdigest())}
    assert on_cluster.render_task(job, scene, data) == {
        "fields": {}, "exr": None, "lights": None, "failure": why,
        "cluster": {"worker": "tcp://worker:1", "host": socket.gethostname(), "threads": 0}}


def extract_many(library, out, environment):
    return subprocess.run([sys.executable, "-m", "addon", "extract-many", str(library), "-n", "4", "--out", str(out),
                           "--workers", "1"], capture_output=True, text=True, timeout=300, cwd=REPO,
                          env=environment)


def test_on_a_cluster_a_refused_cache_stops_the_run_in_one_line_and_a_planted_copy_is_repaired(cache_home, tmp_path,
                                                                                               probe):
    pytest.importorskip("distributed")
    path, data, sha256, _ = probe
    environment = {**os.environ, "XDG_CACHE_HOME": str(cache_home)}
    private_folders(cache_home, "median-cut-lights")
    (tmp_path / "elsewhere").mkdir()
    (cache_home / "median-cut-lights" / "inputs").symlink_to(tmp_path / "elsewhere")
    refused = extract_many(tmp_path / "library", tmp_path / "out", environment)
    assert refused.returncode == 2
    assert refused.stderr.strip().splitlines()[-1] == "python -m addon extract-many: error: " + refusal(
        cache_home / "median-cut-lights" / "inputs", "is a symbolic link")
    assert "Traceback" not in refused.stderr and not (tmp_path / "out" / "summary.json").exists()

    (cache_home / "median-cut-lights" / "inputs").unlink()
    private_folders(cache_home, "median-cut-lights/inputs", f"median-cut-lights/inputs/{sha256}")
    copy_path(cache_home, sha256, "sun.exr").write_bytes(b"\0" * len(data))
    repaired = extract_many(tmp_path / "library", tmp_path / "out", environment)
    assert repaired.returncode == 0, repaired.stderr
    assert "1 of 1 probes have light lists" in repaired.stderr
    assert (f"{copy_path(cache_home, sha256, 'sun.exr')} on {socket.gethostname()} was not the input file of its "
            "hash (other contents); written again from the bytes the cluster sent") in repaired.stderr
    assert copy_path(cache_home, sha256, "sun.exr").read_bytes() == data
