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
