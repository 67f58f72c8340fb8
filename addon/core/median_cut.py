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


def median_cut_regions(energy_map, count, bounds=None):
    """Half-open pixel rectangles (x0, y0, x1, y1), y from the top row, tiling the image (or the
    rectangle ``bounds`` of it).

    A half keeps its part of its parent's cumulative energy along the cut, so a half cut the
    same way again needs no pass over its pixels.
    """
    regions = [(bounds or (0, 0, energy_map.width, energy_map.height), None)]
    while len(regions) < count:
        splittable = [k for k, ((x0, y0, x1, y1), _) in enumerate(regions) if (x1 - x0) * (y1 - y0) > 1]
        wanted = count - len(regions)
        if wanted < len(splittable):  # never in the first round: each region here is a half, with its energy
            splittable.sort(key=lambda k: -float(regions[k][1][1][-1]))  # the last of its cumulative energy
            splittable = splittable[:wanted]
        halves = dict(zip(splittable, in_threads(lambda k: split_at_median(energy_map, *regions[k]), splittable)))
        regions = [half for k, entry in enumerate(regions) for half in halves.get(k, (entry,))]
    return [region for region, _ in regions]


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


def split_at_median(energy_map, region, inherited=None):
    """The two halves of the region, each with (whether it was cut between columns, its
    cumulative energy along that cut). ``inherited`` is the region's own, from its parent."""
    x0, y0, x1, y1 = region
    across_columns = cuts_across_columns(energy_map, region)
    if inherited is not None and inherited[0] == across_columns:
        cumulative = inherited[1]
    else:
        cumulative = (energy_map.column_cumulative if across_columns else energy_map.row_cumulative)(*region)
    offset = most_even_cut(cumulative)
    before, after = (across_columns, cumulative[:offset + 1]), (across_columns, cumulative[offset:] - cumulative[offset])
    if across_columns:
        return ((x0, y0, x0 + offset, y1), before), ((x0 + offset, y0, x1, y1), after)
    return ((x0, y0, x1, y0 + offset), before), ((x0, y0 + offset, x1, y1), after)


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
