"""Checks every split method must pass: shared by the median-cut and variance tests."""

import numpy as np

from addon.core.sphere import row_solid_angles


def exact_total(radiance):
    """Sum of L * solid angle over the whole image, in float64."""
    height, width = radiance.shape[:2]
    return (radiance.astype(np.float64) * row_solid_angles(height, width)[:, None, None]).sum(axis=(0, 1))


def coverage(regions, height, width):
    """How many regions cover each pixel (a tiling has 1 everywhere)."""
    covered = np.zeros((height, width), np.int64)
    for x0, y0, x1, y1 in regions:
        assert 0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height
        covered[y0:y1, x0:x1] += 1
    return covered


def generic_probes(max_height):
    """Hypothesis strategy: small probes of continuous random radiance (so that no two regions
    tie by chance), some with black columns (so that black regions tie exactly)."""
    from hypothesis import strategies as st

    @st.composite
    def draw_probe(draw):
        height = draw(st.integers(1, max_height))
        width = draw(st.sampled_from([2 * height, 2 * height, height + 1]))
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        radiance = (rng.random((height, width, 3)) ** 4 * 1e3).astype(np.float32)
        if draw(st.booleans()):
            radiance *= (np.arange(width) % 3 == 0)[None, :, None]
        return radiance

    return draw_probe()


def block_average(radiance, factor):
    """A real probe made small enough for a brute-force cut: the mean of factor x factor blocks."""
    height, width = radiance.shape[0] // factor, radiance.shape[1] // factor
    blocks = radiance[:height * factor, :width * factor].reshape(height, factor, width, factor, 3)
    return blocks.mean(axis=(1, 3), dtype=np.float64).astype(np.float32)
