"""A first cut along the world's horizon, so that no light stands for sky and ground at once.

A region that straddles the horizon puts the power of both sides at one direction, often
grazing or below the ground, where the ground then blocks light that really came from above
it. Cutting the image at the horizon first keeps every region on one side.

The world's horizon is a row boundary of the image only while the lookup keeps the world's
up axis: no rotation, a turn about Z, scales, or a flip of Z. Then the horizon (elevation 0,
v = 1/2) lies between rows H//2 - 1 and H//2 (through the middle row's centre when H is odd).
"""

import numpy as np

from .probe import ProbeError

TOLERANCE = 1e-9


def horizon_is_a_row(lookup_matrix):
    """Whether the world's horizon (z = 0) is looked up on the image's horizon, i.e. the lookup
    maps the horizontal plane onto itself: its third row has no x or y part."""
    matrix = np.asarray(lookup_matrix, np.float64)
    return bool(np.all(np.abs(matrix[2, :2]) <= TOLERANCE * np.abs(matrix).max()))


def horizon_halves(width, height):
    """The two half-open rectangles (x0, y0, x1, y1) above and below the horizon row boundary."""
    row = height // 2
    if row == 0:
        raise ProbeError(f"a {width}x{height} image has no rows on both sides of the horizon")
    return (0, 0, width, row), (0, row, width, height)


def share_counts(count, energies, capacities):
    """Split ``count`` lights between regions in proportion to their ``energies`` (largest
    remainders first), at least one each and at most each region's ``capacities`` (pixels)."""
    energies = np.asarray(energies, np.float64)
    if count < len(energies):
        raise ProbeError(f"a horizon split needs at least {len(energies)} lights, got {count}")
    total = energies.sum()
    ideal = count * (energies / total if total > 0 else np.full(len(energies), 1.0 / len(energies)))
    shares = np.clip(np.floor(ideal).astype(np.int64), 1, capacities)
    order = np.argsort(-(ideal - np.floor(ideal)), kind="stable")
    while shares.sum() < count:
        grown = False
        for index in order:
            if shares.sum() < count and shares[index] < capacities[index]:
                shares[index] += 1
                grown = True
        if not grown:
            raise ProbeError(f"{count} lights do not fit in {int(np.sum(capacities))} pixels")
    while shares.sum() > count:  # the minimum of one each took lights from the others
        excess = np.where(shares > 1, shares - ideal, -np.inf)
        shares[int(np.argmax(excess))] -= 1
    return [int(share) for share in shares]
