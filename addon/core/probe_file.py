"""Reading light probes from disk: OpenEXR through the OpenEXR library, Radiance .hdr
with the core's own decoder (radiance.py).

Files are recognised by their first bytes, not their names. Pixels come back as float32,
row 0 at the top of the picture, before any validation (see probe.prepare_radiance).
The size a file declares is checked against free memory before its pixels are read, and
the libraries' own messages on stdout/stderr are silenced: every failure is one ProbeError.

Why a decoder of our own for .hdr (measured, docs/measurements.md): it gives OpenImageIO's
float32 values bit for bit, and so Blender's, which reads .hdr through OpenImageIO (OpenCV and
imagecodecs do not); it needs nothing but NumPy; on one core it takes about OpenImageIO's time,
and it spreads over all cores, where OpenImageIO decodes on one.
"""

import contextlib
import hashlib
import io
import os
import sys

import numpy as np

from .parallel import thread_count
from .probe import ProbeError, allocate, out_of_memory
from .radiance import read_radiance

EXR_MAGIC = b"\x76\x2f\x31\x01"
RADIANCE_MAGICS = (b"#?RADIANCE", b"#?RGBE")
EXR_ROWS_PER_READ = 256  # EXR scanlines per call: a multiple of every compression's block of lines
INTERLEAVE_PIXELS = 1 << 17  # pixels of a band interleaved at a time: their 1.5 MB of RGB stay in cache


def read_probe_pixels(path):
    """H x W x C float pixels of an EXR or Radiance file."""
    path = require_utf8_path(os.fspath(path))
    if os.path.isdir(path):
        raise ProbeError(f"{path}: is a folder, not an image file")
    try:
        with open(path, "rb") as handle:
            magic = handle.read(10)
    except FileNotFoundError:
        raise ProbeError(f"{path}: no such file") from None
    except OSError as error:
        raise ProbeError(f"{path}: cannot be read ({error.strerror})") from None
    if magic.startswith(EXR_MAGIC):
        return read_exr(path)
    if magic.startswith(RADIANCE_MAGICS):
        return read_radiance(path)
    raise ProbeError(f"{path}: not an OpenEXR or Radiance .hdr image")


def require_utf8_path(path):
    """``path``; ProbeError where its name holds bytes that are not UTF-8 (which Python keeps as surrogates):
    the OpenEXR binding crashes the process on such a path, and USD and Dask refuse it."""
    try:
        path.encode("utf-8")
    except UnicodeEncodeError:
        raise ProbeError(f"{path}: its path is not valid UTF-8, which the image libraries, USD and Dask cannot "
                         "take; rename it") from None
    return path


def read_exr(path):
    """Float32 pixels of level 0 of the first part of a scanline or tiled EXR: RGB (any
    alpha dropped) or luminance-only Y (H x W).

    Read band by band, converted from half by the library on all cores straight into the
    float32 image: a half image and its float copy are never in memory together.
    """
    try:
        import Imath
        import OpenEXR
    except ImportError:
        raise ProbeError(f"{path}: reading EXR needs the OpenEXR package (pip install OpenEXR)") from None
    if hasattr(OpenEXR, "set_global_thread_count"):  # not in the bindings of every OpenEXR 3.x
        OpenEXR.set_global_thread_count(thread_count())
    with native_output_silenced():
        try:
            exr = OpenEXR.InputFile(path)
            header = exr.header()
            window = header["dataWindow"]
            names = set(header["channels"])
        except Exception:  # OpenEXR raises plain RuntimeError/Exception for damaged files
            raise ProbeError(f"{path}: not a readable EXR file (its header is damaged)") from None
        try:
            return _read_exr_pixels(exr, path, window, names, Imath.PixelType(Imath.PixelType.FLOAT))
        finally:
            exr.close()


def _read_exr_pixels(exr, path, window, names, float_type):
    wanted = ["R", "G", "B"] if {"R", "G", "B"} <= names else ["Y"] if "Y" in names else None
    if wanted is None:
        raise ProbeError(f"{path}: EXR has no RGB or Y channels (found {', '.join(sorted(names))})")
    width, height = window.max.x - window.min.x + 1, window.max.y - window.min.y + 1
    what = f"{path}: a {width}x{height} EXR"
    pixels = allocate((height, width, len(wanted)), np.float32, what)
    for start in range(0, height, EXR_ROWS_PER_READ):
        stop = min(start + EXR_ROWS_PER_READ, height)
        try:
            planes = exr.channels(wanted, float_type, window.min.y + start, window.min.y + stop - 1)
        except MemoryError:
            raise out_of_memory(what, pixels.nbytes) from None
        except Exception:
            raise ProbeError(f"{path}: the EXR file is truncated or corrupt (its pixels cannot be decoded)") from None
        planes = [np.frombuffer(plane, np.float32).reshape(stop - start, width) for plane in planes]
        step = max(1, INTERLEAVE_PIXELS // width)  # each channel's strided writes then hit the cache
        for row in range(start, stop, step):
            end = min(row + step, stop)
            for channel, plane in enumerate(planes):
                pixels[row:end, :, channel] = plane[row - start:end - start]
    return pixels if len(wanted) == 3 else pixels[:, :, 0]


def _stop_exr_threads():
    """Stop OpenEXR's thread pool before this process forks. A forked child (a multiprocessing or
    test-runner worker) would inherit the pool without its threads, and its first EXR read would
    wait for them forever (tearing that pool down in the child crashes). read_exr starts a new
    pool at its next read, in the parent and in the child."""
    if hasattr(sys.modules.get("OpenEXR"), "set_global_thread_count"):  # imported, and a binding that has it
        sys.modules["OpenEXR"].set_global_thread_count(0)


if hasattr(os, "register_at_fork"):  # POSIX
    os.register_at_fork(before=_stop_exr_threads)


@contextlib.contextmanager
def native_output_silenced():
    """Send stdout and stderr - Python's and the file descriptors beneath - to nowhere while
    a library reads a file, so that its own reports (OpenEXR prints corrupt-chunk errors
    from C and a warning through Python) do not reach the user; the error is reported once,
    as a ProbeError."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    quiet = contextlib.ExitStack()
    quiet.enter_context(contextlib.redirect_stdout(io.StringIO()))
    quiet.enter_context(contextlib.redirect_stderr(io.StringIO()))
    try:
        saved = [os.dup(1), os.dup(2)]
    except OSError:  # no such descriptors (an embedded interpreter): Python's streams only
        with quiet:
            yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        with quiet:
            yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for descriptor in saved + [devnull]:
            os.close(descriptor)


def file_sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()
