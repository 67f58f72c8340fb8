"""The ledger of an output folder: what the runs of compare.py (results.json) or extract-many
(summary.json) made there, so that an interrupted run resumes and a second one does nothing.

The ledger is rewritten whole and atomically after every item, so a run lost midway loses at
most the item in progress. A file that is not a ledger of the same kind is refused, not
overwritten: it may be the user's.

Two runs on one folder would each rewrite the ledger from their own memory and lose the
other's work, so a run holds an operating-system lock on ``FOLDER/.compare.lock``: flock
on Linux and macOS, msvcrt.locking on Windows (where Blender runs too). The operating system
drops the lock when its process ends, even when it is killed (Ctrl+C ends a run at once),
so there are no stale locks to guess about. The file holds the holder's process id, host
and start time, which is how a refused run names the other one; it is removed when the
run ends.
"""

import contextlib
import datetime
import json
import os
import socket
import sys

from .core.light_list import read_earlier_json, write_json_atomically

LOCK_NAME = ".compare.lock"
WINDOWS_LOCK_OFFSET = 1 << 30  # msvcrt locks bytes; this one is past the text, which stays readable


class LedgerError(Exception):
    """The output folder cannot be used as asked; the message is the whole line shown (exit 2)."""


class Ledger:
    """The ledger file ``name`` in ``folder``, of runs that ``what`` names ("comparison run")."""

    def __init__(self, folder, name, what):
        self.folder, self.path, self.what = folder, os.path.join(folder, name), what

    @contextlib.contextmanager
    def held(self):
        """Hold the folder for one run (made if needed): a second run is refused while this one goes on."""
        try:
            os.makedirs(self.folder, exist_ok=True)
            with FolderLock(self.folder, self.what):
                yield self
        except FolderInUse as error:
            raise LedgerError(str(error)) from None

    def earlier(self, force, is_ours, kind):
        """The document an earlier run left (None where there is none, and with ``force``). LedgerError
        where it cannot be read, or ``is_ours(document)`` says it is not ``kind`` ("a summary of
        extract-many")."""
        if force or not os.path.isfile(self.path):
            return None
        try:
            document = read_earlier_json(self.path)
        except ValueError as error:
            raise LedgerError(str(error)) from None
        if not is_ours(document):
            raise LedgerError(f"{self.path} is not {kind}; pass --force to replace it or choose another --out")
        return document

    def write(self, document):
        write_json_atomically(self.path, document)


class FolderInUse(Exception):
    """Another process holds the folder; the message names it."""


class FolderLock:
    """``with FolderLock(folder):`` holds the folder or raises FolderInUse at once."""

    def __init__(self, folder, what="comparison run"):
        self.path = os.path.join(folder, LOCK_NAME)
        self.what = what  # how a refusal names the holder
        self.stream = None

    def __enter__(self):
        while self.stream is None:
            stream = os.fdopen(os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666), "r+", encoding="utf-8")
            if not _try_lock(stream):
                stream.close()
                raise FolderInUse(f"{os.path.dirname(self.path)} is in use by {_holder(self.path, self.what)}; wait "
                                  "for it to finish or choose another --out")
            if _same_file(stream, self.path):
                self.stream = stream
            else:  # the last holder removed the file between our open and our lock: take the new one
                stream.close()
        self.stream.seek(0)  # the first line is read; no truncation, which a Windows byte lock may forbid
        self.stream.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                      "started": datetime.datetime.now().isoformat(timespec="seconds")}) + "\n")
        self.stream.flush()
        return self

    def __exit__(self, *exception):
        if sys.platform == "win32":  # an open file cannot be removed there: release first
            self.stream.close()
            _remove(self.path)
        else:  # remove while still holding it, so no one locks a file that is about to vanish
            _remove(self.path)
            self.stream.close()
        self.stream = None


def _try_lock(stream):
    if sys.platform == "win32":
        import msvcrt

        stream.seek(WINDOWS_LOCK_OFFSET)
        try:
            msvcrt.locking(stream.fileno(), msvcrt.LK_NBLCK, 1)
        except OSError:
            return False
        return True
    import fcntl

    try:
        fcntl.flock(stream.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True


def _same_file(stream, path):
    try:
        on_disk = os.stat(path)
    except FileNotFoundError:
        return False
    held = os.fstat(stream.fileno())
    return (on_disk.st_dev, on_disk.st_ino) == (held.st_dev, held.st_ino)


def _holder(path, what):
    """"another comparison run (process 123 on host, started 2026-01-02T03:04:05)", or as much of it as the
    file says."""
    try:
        with open(path, encoding="utf-8") as stream:
            holder = json.loads(stream.readline() or "{}")
    except (OSError, ValueError):
        holder = {}
    if not isinstance(holder, dict) or "pid" not in holder:
        return f"another {what}"
    return (f"another {what} (process {holder['pid']} on {holder.get('host', 'an unknown host')}, "
            f"started {holder.get('started', 'at an unknown time')})")


def _remove(path):
    try:
        os.remove(path)
    except OSError:  # another run holds it now (Windows), or it is gone already
        pass
