"""Debevec's median cut (SIGGRAPH 2006): split the probe into regions of equal energy.

Every round cuts each region across its longest side - width measured on the sphere, as
(x1 - x0) * sin(theta) at the region's middle row - at the cut that divides its energy
most evenly. When the requested count is not a power of two, the last round cuts the
brightest regions first, so exactly ``count`` regions come back for any count from 1 to
the number of pixels.
"""

import math

import numpy as np

from .parallel import in_threads


def median_cut_regions(energy_map, count):
    """Half-open pixel rectangles (x0, y0, x1, y1), y from the top row, tiling the image."""
    regions = [(0, 0, energy_map.width, energy_map.height)]
    while len(regions) < count:
        splittable = [k for k, r in enumerate(regions) if (r[2] - r[0]) * (r[3] - r[1]) > 1]
        wanted = count - len(regions)
        if wanted < len(splittable):
            energies = dict(zip(splittable, in_threads(lambda k: energy_map.region_energy(*regions[k]), splittable)))
            splittable.sort(key=lambda k: -energies[k])
            splittable = splittable[:wanted]
        halves = dict(zip(splittable, in_threads(lambda k: split_at_median(energy_map, regions[k]), splittable)))
        regions = [half for k, region in enumerate(regions) for half in halves.get(k, (region,))]
    return regions


def cuts_across_columns(energy_map, region):
    """True when the region's longest side is its width, so the cut runs between columns."""
    x0, y0, x1, y1 = region
    if x1 - x0 == 1:
        return False
    if y1 - y0 == 1:
        return True
    middle_theta = math.pi * (y0 + y1) / (2.0 * energy_map.height)
    width_radians = (x1 - x0) * (2.0 * math.pi / energy_map.width) * math.sin(middle_theta)
    height_radians = (y1 - y0) * (math.pi / energy_map.height)
    return width_radians >= height_radians


def split_at_median(energy_map, region):
    x0, y0, x1, y1 = region
    if cuts_across_columns(energy_map, region):
        cut = x0 + most_even_cut(energy_map.column_cumulative(*region))
        return (x0, y0, cut, y1), (cut, y0, x1, y1)
    cut = y0 + most_even_cut(energy_map.row_cumulative(*region))
    return (x0, y0, x1, cut), (x0, cut, x1, y1)


def most_even_cut(cumulative):
    """Offset (1 .. len-2) of the inner boundary that splits ``cumulative``'s total most evenly.

    ``cumulative`` is the energy before each boundary, 0 first and the total last. Ties - a
    black region, or a bright pixel among black ones - go to the boundary nearest the
    middle, so regions stay as square as the energy allows.
    """
    total = max(float(cumulative[-1]), 0.0)
    imbalance = np.abs(2.0 * cumulative[1:-1] - total)
    candidates = np.flatnonzero(imbalance <= imbalance.min() + 1e-12 * total)
    middle = (len(cumulative) - 1) / 2.0
    return 1 + int(candidates[np.argmin(np.abs(candidates + 1 - middle))])
