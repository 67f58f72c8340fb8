"""Turning pixels from any source into a radiance array the median cut can trust."""

import os

import numpy as np

from .parallel import bands, in_threads, thread_count

BAND_PIXELS = 1 << 16  # pixels validated per step: a band stays in cache for its few passes

class ProbeError(ValueError):
    """A probe that cannot be turned into lights; the message is meant for the user."""


def out_of_memory(what, needed_bytes):
    """The one-line error for work that does not fit in memory, saying how much it needed."""
    return ProbeError(f"{what} needs {needed_bytes / 2**30:.2f} GiB of memory, more than is free; "
                      "use a smaller image or free memory")


def allocate(shape, dtype, what):
    """``np.empty(shape, dtype)``, refused with out_of_memory before allocating when the size
    a file declares cannot fit (an address-space limit, or more than the machine has)."""
    needed = int(np.prod(shape, dtype=np.float64) * np.dtype(dtype).itemsize)
    free = free_memory_bytes()
    if free is not None and needed > free:
        raise out_of_memory(what, needed)
    try:
        return np.empty(shape, dtype)
    except (MemoryError, ValueError):  # ValueError: larger than NumPy can index
        raise out_of_memory(what, needed) from None


def free_memory_bytes():
    """What this process could still allocate, where the system says (Linux); else None."""
    limits = []
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/statm") as handle:
                limits.append(soft - int(handle.read().split()[0]) * os.sysconf("SC_PAGE_SIZE"))
    except (ImportError, OSError, ValueError):
        pass
    try:
        with open("/proc/meminfo") as handle:
            fields = dict(line.split(":", 1) for line in handle)
        limits.append(int(fields["MemAvailable"].split()[0]) * 1024 + int(fields["SwapFree"].split()[0]) * 1024)
    except (OSError, KeyError, ValueError):
        pass
    return min(limits) if limits else None


def prepare_radiance(pixels, force_aspect=False, name="probe"):
    """Validate an H x W x C image (row 0 at the top) and return float32 RGB radiance.

    One channel is taken as grey, a fourth (alpha) is dropped, negative values (ringing
    from resampling or DWA compression) are clamped to 0. NaN or infinite pixels, and an
    image with no light left at all, are refused: no light can be placed from them.
    A contiguous float32 RGB image is cleaned in place; anything else is converted into
    one new array. The work goes in bands of rows on all cores, so no temporary is larger
    than a band.
    """
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 3, 4) or min(pixels.shape[:2]) < 1:
        raise ProbeError(f"{name}: expected an H x W image with 1, 3 or 4 channels, got shape {pixels.shape}")
    height, width = pixels.shape[:2]
    if width != 2 * height and not force_aspect:
        raise ProbeError(
            f"{name}: {width}x{height} is not a 2:1 lat-long (equirectangular) image; "
            "pass --force-aspect to use it anyway")
    source = pixels[:, :, :3]
    in_place = source.dtype == np.float32 and source.shape[2] == 3 and source.flags.c_contiguous
    rgb = source if in_place else allocate((height, width, 3), np.float32, f"{name}: a {width}x{height} image")

    def clean(rows):
        band = rgb[rows]
        if not in_place:
            np.copyto(band, source[rows])  # a single channel broadcasts to grey
        with np.errstate(invalid="ignore"):  # +inf and -inf add to NaN, silently: the bad pixels are counted
            total = float(np.add.reduce(band, axis=None, dtype=np.float64))  # NaN or inf: not finite
        bad = 0 if np.isfinite(total) else int(np.count_nonzero(~np.isfinite(band).all(axis=2)))
        if band.min() < 0.0:
            np.maximum(band, 0.0, out=band)
        return bad, band.max() > 0.0

    results = in_threads(clean, bands(height, max(thread_count(), height * width // BAND_PIXELS)))
    bad_count = sum(bad for bad, _ in results)
    if bad_count:
        raise ProbeError(f"{name}: {bad_count} pixel(s) are NaN or infinite")
    if not any(lit for _, lit in results):
        raise ProbeError(f"{name}: every pixel is black (0 or negative): there is no light to turn into lights")
    return rgb
