"""One comparison run per --out folder (addon/ledger.py), without Blender."""

import json
import os
import signal
import socket
import subprocess
import sys

import pytest

from addon.ledger import LOCK_NAME, FolderInUse, FolderLock

from tests.conftest import REPO

HOLD = "import sys, time; from addon.ledger import FolderLock\n" \
       "with FolderLock(sys.argv[1]):\n    print('held', flush=True)\n    time.sleep(120)\n"


def holder(folder):
    """A separate process holding ``folder``'s lock, started and holding when this returns."""
    process = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], cwd=REPO, stdout=subprocess.PIPE,
                               text=True)
    assert process.stdout.readline() == "held\n"
    return process


def test_a_second_holder_is_refused_with_the_first_ones_process_and_host(tmp_path):
    process = holder(tmp_path)
    try:
        with pytest.raises(FolderInUse) as refused:
            with FolderLock(tmp_path):
                pytest.fail("the folder was taken twice")
        message = str(refused.value)
        assert f"process {process.pid} on {socket.gethostname()}" in message and "\n" not in message
        assert message.startswith(f"{tmp_path} is in use by another comparison run")
    finally:
        process.kill()
        process.wait()


def test_a_killed_holder_leaves_no_lock_behind(tmp_path):
    process = holder(tmp_path)
    process.send_signal(signal.SIGKILL)  # as Ctrl+C ends a run: no clean-up code runs
    process.wait()
    assert os.path.exists(tmp_path / LOCK_NAME)  # the file stays, its lock went with the process
    with FolderLock(tmp_path):
        record = json.loads((tmp_path / LOCK_NAME).read_text().splitlines()[0])
        assert record["pid"] == os.getpid() and record["host"] == socket.gethostname()
    assert not os.path.exists(tmp_path / LOCK_NAME)


def test_the_lock_is_taken_again_after_it_is_released(tmp_path):
    for _ in range(2):
        with FolderLock(tmp_path):
            with pytest.raises(FolderInUse):  # a second file description in this very process is refused too
                FolderLock(tmp_path).__enter__()
    assert os.listdir(tmp_path) == []
