"""Output files: all or nothing, the mode open() would give a new file, a replaced file's own mode,
symbolic links written through and special files written into, for every format and the overlay PNG."""

import os
import stat
import subprocess
import sys
import threading
from contextlib import contextmanager

import numpy as np
import pytest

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
