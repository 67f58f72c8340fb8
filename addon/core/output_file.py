"""Writing an output file as a user expects: all or nothing, with the permissions open() would give.

The contents go to a temporary name in the target's folder and are renamed over the target, so a
reader never sees half a file and a failure leaves nothing behind. Around that rename:

- a new file gets the mode ``open()`` gives (0666 less the umask, or a folder's default ACL): the
  temporary file is created that way and its mode is kept even where a library rewrites it;
- a file being replaced keeps its mode (and its owner and group, where we may set them), as writing
  into it would; one we may not write to is refused, as ``open()`` would refuse it;
- a symbolic link is written through: its target is replaced and the link stays;
- a target that is not a regular file (``/dev/null``, a FIFO) is written into, never renamed over
  (its temporary file is then made in the system's temporary folder).

A hard-linked file is replaced by a new file: its other names keep the old contents.
"""

import errno
import os
import secrets
import shutil
import stat
import tempfile
from contextlib import contextmanager

from .probe import ProbeError


@contextmanager
def replacing(path, suffix=""):
    """Yield a temporary path beside ``path`` (ending in ``suffix``, for libraries that pick a file
    format by name); when the block succeeds, the file written there becomes ``path``."""
    target = os.path.realpath(os.fspath(path))
    existing = _existing_stat(target)
    if existing is not None and not os.access(target, os.W_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(path))
    special = existing is not None and not stat.S_ISREG(existing.st_mode)
    folder = tempfile.gettempdir() if special else os.path.dirname(target)  # one may not write in /dev
    temporary, new_file_mode = _create_temporary(folder, suffix)
    try:
        yield temporary
        if special:
            with open(temporary, "rb") as source, open(target, "wb") as destination:
                shutil.copyfileobj(source, destination)
            os.unlink(temporary)
            return
        if existing is None:
            os.chmod(temporary, new_file_mode)
        else:
            _take_over_ownership(temporary, existing)
        os.replace(temporary, target)
    except BaseException:
        if os.path.lexists(temporary):
            os.unlink(temporary)
        raise


def require_writable(path, what="output"):
    """ProbeError (one line) unless ``path`` names a file that can be written: a name given (else
    the message names ``what``, an option say), not a folder nor a name ending in a separator, in a
    folder that exists and may be written to."""
    path = os.fspath(path)
    if not path:
        raise ProbeError(f"{what}: no file name given; name the file to write")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path) or path.endswith((os.sep, os.altsep or os.sep)):
        raise ProbeError(f"{path}: is a folder, expected a file name")
    if not os.path.isdir(folder):
        raise ProbeError(f"{path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK):
        raise ProbeError(f"{path}: folder {folder} is not writable")


def write_bytes_atomically(path, data):
    """Write ``data`` to ``path`` as described in the module docstring."""
    with replacing(path) as temporary:
        with open(temporary, "wb") as stream:
            stream.write(data)


def _existing_stat(target):
    try:
        return os.stat(target)
    except FileNotFoundError:
        return None


def _create_temporary(folder, suffix):
    """A new empty file ``.tmp-<12 random hex digits><suffix>`` in ``folder`` made as ``open()``
    makes one, and the mode it got; FileExistsError once 100 such names were all in use."""
    for _ in range(100):
        temporary = os.path.join(folder, f".tmp-{secrets.token_hex(6)}{suffix}")
        try:
            handle = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        mode = stat.S_IMODE(os.fstat(handle).st_mode)
        os.close(handle)
        return temporary, mode
    raise FileExistsError(errno.EEXIST, "no free temporary file name", folder)


def _take_over_ownership(temporary, existing):
    """Give the new file the replaced file's owner, group and mode (chown first: it may clear mode bits)."""
    if hasattr(os, "chown") and (existing.st_uid, existing.st_gid) != (os.getuid(), os.getgid()):
        try:
            os.chown(temporary, existing.st_uid, existing.st_gid)
        except PermissionError:
            pass  # only root may give a file away; the mode is still kept
    os.chmod(temporary, stat.S_IMODE(existing.st_mode))
