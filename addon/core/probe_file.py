"""Reading light probes from disk: OpenEXR through the OpenEXR library, Radiance .hdr
through OpenImageIO.

Files are recognised by their first bytes, not their names. Pixels come back as stored,
row 0 at the top of the picture, before any validation (see probe.prepare_radiance).
The size a file declares is checked against free memory before its pixels are read, and
the libraries' own messages on stdout/stderr are silenced: every failure is one ProbeError.

Why OpenImageIO for .hdr (measured, README "Speed and memory"): it decodes m * 2^(e - 136)
exactly as Blender's loader does (a test compares them bit for bit), read band by band into
the float32 image it needs 1.2x the image at its peak, and it was faster than the fastest
NumPy decoder we could write. The add-on does not need it: inside Blender, .hdr worlds are
read by Blender's own loader.
"""

import contextlib
import hashlib
import io
import os
import sys

import numpy as np

from .parallel import WORKERS
from .probe import ProbeError, allocate, free_memory_bytes, out_of_memory

EXR_MAGIC = b"\x76\x2f\x31\x01"
RADIANCE_MAGICS = (b"#?RADIANCE", b"#?RGBE")
ROWS_PER_READ = 64  # scanlines OpenImageIO converts to float per call
# OpenImageIO's orientation of an image stored as it is shown, flipped left-right, turned
# half a turn, flipped top-bottom (Radiance's +Y / -X resolution lines).
_FLIPS = {1: (False, False), 2: (False, True), 3: (True, True), 4: (True, False)}


def read_probe_pixels(path):
    """H x W x C float pixels of an EXR or Radiance file."""
    path = os.fspath(path)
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


def read_exr(path):
    """Level 0 of the first part of a scanline or tiled EXR: RGB(A) or luminance-only Y,
    in the file's pixel type (half or float), decoded on all cores."""
    try:
        import OpenEXR
    except ImportError:
        raise ProbeError(f"{path}: reading EXR needs the OpenEXR package (pip install OpenEXR)") from None
    with native_output_silenced():
        try:
            with OpenEXR.File(path, header_only=True) as exr:  # the header is gone once the file closes
                (x0, y0), (x1, y1) = exr.header()["dataWindow"]
                channel_count = len(exr.header()["channels"])
        except Exception:  # OpenEXR raises plain RuntimeError/Exception for damaged files
            raise ProbeError(f"{path}: not a readable EXR file (its header is damaged)") from None
        width, height = int(x1 - x0 + 1), int(y1 - y0 + 1)
        # half pixels as stored plus the float32 RGB image they become
        needed = width * height * (2 * channel_count + 12)
        free = free_memory_bytes()
        if free is not None and needed > free:
            raise out_of_memory(f"{path}: a {width}x{height} EXR", needed)
        try:
            with OpenEXR.File(path, num_threads=WORKERS) as exr:
                channels = {name: channel.pixels for name, channel in exr.channels().items()}
        except MemoryError:
            raise out_of_memory(f"{path}: a {width}x{height} EXR", needed) from None
        except Exception:
            free = free_memory_bytes()
            if free is not None and needed > free:
                raise out_of_memory(f"{path}: a {width}x{height} EXR", needed) from None
            raise ProbeError(f"{path}: the EXR file is truncated or corrupt (its pixels cannot be decoded)") from None
    for name in ("RGB", "RGBA"):
        if name in channels:
            return channels[name][:, :, :3]
    if "Y" in channels:
        return channels["Y"]
    raise ProbeError(f"{path}: EXR has no RGB or Y channels (found {', '.join(sorted(channels))})")


def read_radiance(path):
    """Float32 RGB pixels of a Radiance .hdr, row 0 at the top of the picture."""
    try:
        import OpenImageIO
    except ImportError:
        raise ProbeError(f"{path}: reading .hdr needs the OpenImageIO package (pip install OpenImageIO)") from None
    with open(path, "rb") as handle:
        header = handle.read(1 << 16).split(b"\n\n", 1)[0]
    for line in header.split(b"\n"):
        if line.startswith(b"FORMAT=") and line.strip() != b"FORMAT=32-bit_rle_rgbe":
            raise ProbeError(f"{path}: unsupported Radiance format {line.decode(errors='replace')} "
                             "(only 32-bit_rle_rgbe)")
    with native_output_silenced():
        image = OpenImageIO.ImageInput.open(path)
        if image is None:
            raise ProbeError(f"{path}: not a readable Radiance .hdr file ({OpenImageIO.geterror().strip()})")
        try:
            spec = image.spec()
            orientation = spec.get_int_attribute("Orientation", 1)
            if orientation not in _FLIPS:
                raise ProbeError(f"{path}: unsupported Radiance resolution line (only ±Y H ±X W)")
            pixels = allocate((spec.height, spec.width, 3), np.float32, f"{path}: a {spec.width}x{spec.height} image")
            flip_rows, flip_columns = _FLIPS[orientation]
            target = pixels[::-1] if flip_rows else pixels
            target = target[:, ::-1] if flip_columns else target
            for start in range(0, spec.height, ROWS_PER_READ):
                stop = min(start + ROWS_PER_READ, spec.height)
                rows = image.read_scanlines(0, 0, start, stop, 0, 0, 3, "float")
                if rows is None:
                    raise ProbeError(f"{path}: the Radiance file is truncated or corrupt "
                                     f"({image.geterror().strip() or 'unreadable scanlines'})")
                target[start:stop] = rows
        finally:
            image.close()
    return pixels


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
