"""Memory for a probe (addon/core/probe.py): refused in one line that says how much, before the
allocation where the system says what is free, or when NumPy's allocation fails."""

import io
import os
import sys

import numpy as np
import pytest

from addon.core import probe
from addon.core.probe import ProbeError, allocate, out_of_memory


@pytest.mark.parametrize("needed, amount", [
    (1610612736, "1.50"),  # 8192 x 16384 x 3 float32: 1.5 x 2^30 bytes
    (2 ** 30 - 2 ** 20 * 6, "0.99"),  # 1018 MiB: 0.99414 GiB, rounded down
    (3 * 2 ** 29 + 2 ** 22, "1.50"),  # 1.5039 GiB
    (2 ** 34 + 2 ** 31 * 3, "22.00"),
])
def test_out_of_memory_says_what_needs_how_many_gib(needed, amount):
    error = out_of_memory("sky.exr: a 16384x8192 image", needed)
    assert isinstance(error, ProbeError)
    assert str(error) == (f"sky.exr: a 16384x8192 image needs {amount} GiB of memory, more than is free; "
                          "use a smaller image or free memory")


def test_a_declared_size_larger_than_what_is_free_is_refused_before_allocating(monkeypatch):
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: 1610612736 - 1)  # one byte short of 1.5 GiB
    monkeypatch.setattr(np, "empty", lambda *args, **kwargs: pytest.fail("allocated anyway"))
    with pytest.raises(ProbeError, match=r"^sky: a 16384x8192 image needs 1\.50 GiB of memory, more than is free"):
        allocate((8192, 16384, 3), np.float32, "sky: a 16384x8192 image")


def test_a_size_that_is_free_is_allocated(monkeypatch):
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: 2 * 3 * 4 * 8)  # exactly 192 bytes free
    pixels = allocate((2, 4, 3), np.float64, "sky")
    assert pixels.shape == (2, 4, 3) and pixels.dtype == np.float64
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: None)  # the system does not say
    assert allocate((3, 6, 1), np.uint8, "sky").shape == (3, 6, 1)


@pytest.mark.parametrize("failure", [MemoryError("Unable to allocate"), ValueError("array is too big")])
def test_a_failed_allocation_is_one_line_with_its_size(monkeypatch, failure):
    def fail(shape, dtype):
        raise failure

    monkeypatch.setattr(probe, "free_memory_bytes", lambda: None)
    monkeypatch.setattr(np, "empty", fail)
    with pytest.raises(ProbeError) as raised:
        allocate((2 ** 20, 2 ** 21, 3), np.float32, "sky")  # 2^41 x 12 bytes = 24576 GiB
    assert str(raised.value) == "sky needs 24576.00 GiB of memory, more than is free; use a smaller image or free memory"
    assert raised.value.__cause__ is None and raised.value.__suppress_context__


def test_numpy_refusing_a_size_it_cannot_index_is_out_of_memory_too(monkeypatch):
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: None)
    with pytest.raises(ProbeError, match=r"^sky needs 13510798882111488\.00 GiB of memory"):
        allocate((2 ** 40, 2 ** 40, 3), np.float32, "sky")  # 2^80 x 12 bytes = 12 x 2^50 GiB: past NumPy's limit


MEMINFO = "MemTotal:       16000000 kB\nMemFree:          100000 kB\nMemAvailable:    3000000 kB\nSwapFree:         500000 kB\n"
UNLIMITED = object()


def fake_system(monkeypatch, files, address_space_limit=UNLIMITED):
    """probe.py's view of a Linux system: ``files`` {path: text} (others missing), an RLIMIT_AS soft
    limit (or none), 4096-byte pages."""
    import resource

    def fake_open(path, *args, **kwargs):
        if path not in files:
            raise FileNotFoundError(2, "No such file or directory", path)
        return io.StringIO(files[path])

    def getrlimit(which):
        assert which == resource.RLIMIT_AS
        soft = resource.RLIM_INFINITY if address_space_limit is UNLIMITED else address_space_limit
        return soft, resource.RLIM_INFINITY

    def sysconf(name):
        if name != "SC_PAGE_SIZE":
            raise ValueError("unrecognized configuration name")
        return 4096

    monkeypatch.setattr(probe, "open", fake_open, raising=False)
    monkeypatch.setattr(resource, "getrlimit", getrlimit)
    monkeypatch.setattr(os, "sysconf", sysconf)


@pytest.mark.skipif(not hasattr(os, "sysconf"), reason="POSIX only")
@pytest.mark.parametrize("files, limit, expected", [
    # no address-space limit: what the system has available, RAM and swap (3000000 + 500000 kB)
    ({"/proc/meminfo": MEMINFO}, UNLIMITED, 3500000 * 1024),
    # a limit of 1 GiB, 25000 pages (of 4096 bytes) already mapped: 2^30 - 102400000 bytes left
    ({"/proc/meminfo": MEMINFO, "/proc/self/statm": "25000 700 400 5 0 123 0\n"}, 2 ** 30, 2 ** 30 - 25000 * 4096),
    # a limit larger than what is available: the smaller of the two
    ({"/proc/meminfo": MEMINFO, "/proc/self/statm": "25000 700 400 5 0 123 0\n"}, 2 ** 40, 3500000 * 1024),
    # a limit but no statm: only what is available
    ({"/proc/meminfo": MEMINFO}, 2 ** 30, 3500000 * 1024),
    # a limit and no meminfo: only the limit
    ({"/proc/self/statm": "25000 700 400 5 0 123 0\n"}, 2 ** 30, 2 ** 30 - 25000 * 4096),
    # nothing the system says: unknown
    ({}, UNLIMITED, None),
    ({"/proc/self/statm": "25000 700 400 5 0 123 0\n"}, UNLIMITED, None),
    ({"/proc/meminfo": MEMINFO.replace("SwapFree", "SwapTotal")}, UNLIMITED, None),  # an older kernel's fields
    ({"/proc/meminfo": MEMINFO.replace("3000000", "lots")}, UNLIMITED, None),
    ({"/proc/meminfo": MEMINFO + "garbage\n"}, UNLIMITED, None),
    ({"/proc/meminfo": MEMINFO, "/proc/self/statm": "many pages\n"}, 2 ** 30, 3500000 * 1024),
])
def test_free_memory_is_the_smaller_of_the_address_space_left_and_what_the_system_has(monkeypatch, files, limit,
                                                                                        expected):
    fake_system(monkeypatch, files, limit)
    assert probe.free_memory_bytes() == expected


def test_without_the_resource_module_free_memory_is_what_the_system_has(monkeypatch):
    # Windows has no resource module
    fake_system(monkeypatch, {"/proc/meminfo": MEMINFO, "/proc/self/statm": "25000 700 400 5 0 123 0\n"}, 2 ** 30)
    monkeypatch.setitem(sys.modules, "resource", None)  # import resource raises ImportError
    assert probe.free_memory_bytes() == 3500000 * 1024


@pytest.mark.skipif(not os.path.exists("/proc/meminfo"), reason="Linux only")
def test_free_memory_on_this_machine_is_a_plausible_size():
    free = probe.free_memory_bytes()
    assert isinstance(free, int) and 0 < free < 2 ** 60
