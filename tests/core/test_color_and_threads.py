"""Luminance (the product's one definition) and the splitting of work into bands of rows."""

import threading

import numpy as np

from addon.core.color import luminance
from addon.core.parallel import bands, in_threads, thread_count


def test_luminance_is_rec709_and_keeps_the_images_precision():
    """Y = 0.2126 R + 0.7152 G + 0.0722 B, in float32 for a float32 image (a 16K probe's luminance in
    float64 would be another 512 MB) and in float64 for a float64 one."""
    rgb = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [[0.0, 0.0, 1.0], [2.0, 4.0, 8.0]]])
    expected = [[0.2126, 0.7152], [0.0722, 2 * 0.2126 + 4 * 0.7152 + 8 * 0.0722]]
    single = luminance(rgb.astype(np.float32))
    assert single.dtype == np.float32 and single.shape == (2, 2)
    np.testing.assert_allclose(single, expected, rtol=1e-6)
    double = luminance(rgb)
    assert double.dtype == np.float64
    np.testing.assert_allclose(double, expected, rtol=1e-15)
    assert luminance(np.array([3.0, 3.0, 3.0])) == 3.0


def test_bands_are_contiguous_nearly_equal_and_never_empty():
    assert bands(10, 4) == [slice(0, 2), slice(2, 5), slice(5, 7), slice(7, 10)]
    assert bands(2, 4) == [slice(0, 1), slice(1, 2)]
    assert bands(0, 3) == []


def test_in_threads_keeps_the_order():
    assert in_threads(lambda x: x * x, range(7)) == [0, 1, 4, 9, 16, 25, 36]
    assert in_threads(str, [5]) == ["5"]


def test_a_thread_limit_of_one_runs_everything_in_the_callers_thread(thread_limit):
    """A cluster worker's share: limit_threads(1) keeps the work off any pool, and bands() follows it."""
    thread_limit(1)
    assert thread_count() == 1 and bands(10) == [slice(0, 10)]
    assert set(in_threads(lambda _: threading.get_ident(), range(6))) == {threading.get_ident()}
    thread_limit(3)
    assert thread_count() == 3 and len(bands(9)) == 3
    thread_limit(0)
    assert thread_count() == 1


def test_two_items_run_at_once_on_two_threads(thread_limit):
    """Each call waits for the other at a barrier: run one after the other, the first would wait
    in vain (and the barrier break after 10 s)."""
    thread_limit(2)
    barrier = threading.Barrier(2, timeout=10.0)
    assert in_threads(lambda item: (barrier.wait(), item)[1], ["a", "b"]) == ["a", "b"]
