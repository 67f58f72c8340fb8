"""Output files: all or nothing, the mode open() would give a new file, a replaced file's own mode,
symbolic links written through and special files written into, for every format and the overlay PNG."""

import errno
import os
import re
import stat
import subprocess
import sys
import threading
from contextlib import contextmanager

import numpy as np
import pytest

from addon.core import output_file
from addon.core.light_formats import write_light_list
from addon.core.output_file import replacing, write_bytes_atomically
from addon.core.png import write_png
from tests.conftest import REPO
from tests.exr_files import write_exr

DOCUMENT = {"format": "median-cut-lights", "version": 1, "source": {"path": "", "width": 2, "height": 1, "sha256": ""},
            "method": "median-cut", "count": 1, "strength_scale": 1.0, "rotation_euler_deg": [0, 0, 0],
            "total_rgb": [1.0, 2.0, 3.0],
            "lights": [{"direction": [1.0, 0.0, 0.0], "rgb": [1.0, 2.0, 3.0], "strength": 1.859,
                        "color": [0.5, 1.1, 1.6], "solid_angle": 1.0, "angle": 1.0, "sun_angle": 1.0,
                        "region": [0, 0, 1, 1], "centroid_px": [0.5, 0.5]}]}
WRITERS = {
    "lights.json": lambda path: write_light_list(path, DOCUMENT),
    "lights.usda": lambda path: write_light_list(path, DOCUMENT),
    "lights.usdc": lambda path: write_light_list(path, DOCUMENT),
    "lights.glb": lambda path: write_light_list(path, DOCUMENT),
    "regions.png": lambda path: write_png(path, np.zeros((2, 4, 3), np.uint8)),
}


@contextmanager
def umask(mask):
    previous = os.umask(mask)
    try:
        yield
    finally:
        os.umask(previous)


def mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("name", WRITERS)
@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_a_new_file_gets_the_mode_open_would_give(tmp_path, name, mask, expected):
    with umask(mask):
        WRITERS[name](tmp_path / name)
        with open(tmp_path / "by_open", "w"):
            pass
    assert mode(tmp_path / name) == mode(tmp_path / "by_open") == expected
    assert sorted(os.listdir(tmp_path)) == sorted(["by_open", name])


@pytest.mark.parametrize("name", WRITERS)
def test_a_replaced_file_keeps_its_mode_and_gets_new_contents(tmp_path, name):
    target = tmp_path / name
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    with umask(0o022):
        WRITERS[name](target)
    assert mode(target) == 0o640 and target.read_bytes() != b"old"
    assert os.listdir(tmp_path) == [name]


def test_a_symbolic_link_is_written_through(tmp_path):
    (tmp_path / "real").mkdir()
    real = tmp_path / "real" / "lights.json"
    real.write_text("old")
    link = tmp_path / "lights.json"
    link.symlink_to(real)
    write_bytes_atomically(link, b"new")
    assert link.is_symlink() and real.read_bytes() == b"new"
    assert os.listdir(tmp_path / "real") == ["lights.json"]


def test_a_special_file_is_written_into_not_replaced(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    write_bytes_atomically(fifo, b"through the pipe")
    reader.join(10)
    assert received == [b"through the pipe"] and stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert os.listdir(tmp_path) == ["pipe"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "lights.json"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="writer failed"):
        with replacing(target) as temporary:
            with open(temporary, "wb") as stream:
                stream.write(b"half")
            raise RuntimeError("writer failed")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["lights.json"]


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root may write any file")
def test_a_read_only_file_is_refused_as_open_would(tmp_path):
    target = tmp_path / "lights.json"
    target.write_text("old")
    os.chmod(target, 0o444)
    with pytest.raises(PermissionError):
        write_bytes_atomically(target, b"new")
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["lights.json"]


def test_the_command_line_gives_its_outputs_the_umask_mode(tmp_path):
    probe = write_exr(tmp_path / "probe.exr", np.random.default_rng(1).random((16, 32, 3)))
    outputs = [tmp_path / name for name in ("lights.json", "lights.gltf", "lights.usda", "regions.png")]
    with umask(0o027):
        for output in outputs[:-1]:
            result = subprocess.run([sys.executable, "-m", "addon", "extract", probe, "-n", "4", "-o", output,
                                     "--overlay", outputs[-1]], cwd=REPO, capture_output=True, text=True, timeout=120)
            assert result.returncode == 0, result.stderr
    assert [mode(output) for output in outputs] == [0o640] * 4


def test_the_temporary_is_a_hidden_random_name_beside_the_target(tmp_path):
    # ".tmp-", 6 random bytes as 12 hex digits (one name in 2^48), then the suffix a library needs
    names = []
    for _ in range(3):
        with replacing(tmp_path / "lights.usdc", suffix=".usdc") as temporary:
            assert os.path.dirname(temporary) == str(tmp_path) and os.path.exists(temporary)
            names.append(os.path.basename(temporary))
            with open(temporary, "wb") as stream:
                stream.write(b"usd")
    assert all(re.fullmatch(r"\.tmp-[0-9a-f]{12}\.usdc", name) for name in names), names
    assert len(set(names)) == 3 and os.listdir(tmp_path) == ["lights.usdc"]


def names_from(tokens, calls):
    """A stand-in for secrets.token_hex giving ``tokens`` in turn (the last one for ever), counting its calls."""
    def token_hex(nbytes):
        calls.append(nbytes)
        return tokens[min(len(calls), len(tokens)) - 1]
    return token_hex


def test_a_temporary_name_in_use_is_skipped_for_the_next(tmp_path, monkeypatch):
    taken = tmp_path / ".tmp-000000000000"
    taken.write_bytes(b"someone else's")
    calls = []
    monkeypatch.setattr(output_file.secrets, "token_hex", names_from(["000000000000", "111111111111"], calls))
    with replacing(tmp_path / "lights.json") as temporary:
        assert os.path.basename(temporary) == ".tmp-111111111111"
        with open(temporary, "wb") as stream:
            stream.write(b"new")
    assert len(calls) == 2 and taken.read_bytes() == b"someone else's"
    assert (tmp_path / "lights.json").read_bytes() == b"new"
    assert sorted(os.listdir(tmp_path)) == [".tmp-000000000000", "lights.json"]


def test_after_100_names_in_use_the_write_is_refused(tmp_path, monkeypatch):
    (tmp_path / ".tmp-000000000000").write_bytes(b"someone else's")
    calls = []
    monkeypatch.setattr(output_file.secrets, "token_hex", names_from(["000000000000"], calls))
    with pytest.raises(FileExistsError) as raised:
        write_bytes_atomically(tmp_path / "lights.json", b"new")
    assert len(calls) == 100
    assert (raised.value.errno, raised.value.strerror, raised.value.filename) == (
        errno.EEXIST, "no free temporary file name", str(tmp_path))
    assert str(raised.value) == f"[Errno {errno.EEXIST}] no free temporary file name: '{tmp_path}'"
    assert os.listdir(tmp_path) == [".tmp-000000000000"]


def another_owner():
    """A (uid, gid) this process may give a file away to that differs from its own, or None."""
    if not hasattr(os, "geteuid"):
        return None
    if os.geteuid() == 0:
        return 12345, 54321
    groups = [group for group in os.getgroups() if group != os.getegid()]
    return (os.geteuid(), groups[0]) if groups else None


@pytest.mark.skipif(not hasattr(os, "chown") or another_owner() is None,
                    reason="needs root, or a second group to give a file to")
def test_a_replaced_file_keeps_its_owner_group_and_mode(tmp_path):
    uid, gid = another_owner()
    target = tmp_path / "lights.json"
    target.write_bytes(b"old")
    os.chown(target, uid, gid)
    os.chmod(target, 0o2640)  # setgid: chown after chmod would clear it
    with umask(0o077):
        write_bytes_atomically(target, b"new")
    status = os.stat(target)
    assert (status.st_uid, status.st_gid, stat.S_IMODE(status.st_mode)) == (uid, gid, 0o2640)
    assert target.read_bytes() == b"new" and os.listdir(tmp_path) == ["lights.json"]


def test_an_owner_we_may_not_give_the_file_to_still_keeps_the_mode(tmp_path, monkeypatch):
    # as an ordinary user replacing another user's file in a folder of ours: chown is refused
    target = tmp_path / "lights.json"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    real_stat = os.stat

    def owned_by_someone_else(path, *args, **kwargs):
        status = real_stat(path, *args, **kwargs)
        if os.fspath(path) != os.path.realpath(target):
            return status
        fields = list(status)
        fields[stat.ST_UID], fields[stat.ST_GID] = os.getuid() + 1, os.getgid() + 1
        return os.stat_result(fields)

    def refuse(path, uid, gid):
        chowns.append((os.path.dirname(path), uid, gid))
        raise PermissionError(errno.EPERM, "Operation not permitted", path)

    chowns = []
    monkeypatch.setattr(os, "stat", owned_by_someone_else)
    monkeypatch.setattr(os, "chown", refuse)
    write_bytes_atomically(target, b"new")
    monkeypatch.undo()
    assert chowns == [(os.path.realpath(tmp_path), os.getuid() + 1, os.getgid() + 1)]
    assert target.read_bytes() == b"new" and mode(target) == 0o640 and os.listdir(tmp_path) == ["lights.json"]


def test_without_chown_a_replaced_file_still_keeps_its_mode(tmp_path, monkeypatch):
    # Windows has no chown, getuid nor getgid: the mode is all there is to keep
    target = tmp_path / "lights.json"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    for name in ("chown", "getuid", "getgid"):
        monkeypatch.delattr(os, name)
    write_bytes_atomically(target, b"new")
    monkeypatch.undo()
    assert target.read_bytes() == b"new" and mode(target) == 0o640 and os.listdir(tmp_path) == ["lights.json"]
