"""Variance minimisation (Viriyothai & Debevec, SIGGRAPH 2009): cut where the light clusters.

Where the median cut halves each region's energy, this method places every cut - along
either axis - where the two halves' energy-weighted variances add up to the least, and
always cuts the region of largest variance next. Lights then sit at the centres of
compact clusters of energy, so a small bright source keeps one light to itself instead
of being split or merged with its dim surroundings.

Metric. A pixel's squared distance from its region's centre is measured in radians on
the sphere's local lat-long metric, ds^2 = dtheta^2 + sin^2(theta) dphi^2, each pixel
with its own row's sin(theta): the variance of a region is

    sum E * (sin^2(theta) * (phi - phi_c)^2 + (theta - theta_c)^2)

with (phi_c, theta_c) the centre that minimises it: theta_c the energy-weighted mean of
theta, phi_c the mean of phi weighted by E * sin^2(theta). Scaling each pixel's phi
offset by its own sin(theta) - rather than one sin(theta) for the whole region, or
scaling phi itself by sin(theta) - keeps the variance independent of where a region
sits in azimuth and honest for tall regions reaching towards a pole, where the pixels'
true azimuthal spread shrinks.

Every term is a sum over the region of E, E*theta, E*theta^2, E*s, E*s*phi and E*s*phi^2
(s = sin^2 theta). A region about to be cut gets these six moments per column (its
energy down each column, weighted by each row's factor) and per row (across each row,
weighted by each column's factor), each one pass over its pixels in float64; prefix sums
of them then score every candidate cut of either axis with a few vector operations, and
give the halves' own moments. A half keeps the profile along its parent's cut (a slice of
the parent's); the profile across the cut is summed for the smaller half only, and the
larger half's is the parent's less the smaller's, so a cut costs a pass over its smaller
half. Nothing the size of the image is made beside the energy map: the method's extra
memory is the median cut's.
"""

import heapq

import numpy as np

from .median_cut import cuts_across_columns
from .sphere import column_azimuths, row_polar_angles

# Values below this fraction of the probe's total (energy, or energy x squared radians)
# are rounding noise of the float64 sums, not light.
NOISE = 1e-12


def variance_cut_regions(energy_map, count, initial_regions=None):
    """Half-open pixel rectangles (x0, y0, x1, y1), y from the top row, tiling the image.

    ``initial_regions`` (a tiling to start from, e.g. the two sides of the horizon) compete
    for the cuts by their variance like any other region.

    Black or single-cluster regions (no variance left) are cut last, brightest first,
    at their geometric middle; single pixels are never cut.
    """
    moments = RegionVariance(energy_map)
    finished, heap, order = [], [], 0

    def add(region, sums):
        nonlocal order
        x0, y0, x1, y1 = region
        if (x1 - x0) * (y1 - y0) == 1:
            finished.append(region)
            moments.forget(region)
            return
        variance, energy = moments.variance_and_energy(region, sums)
        heapq.heappush(heap, (-variance, -energy, order, region))
        order += 1

    for region in initial_regions or [(0, 0, energy_map.width, energy_map.height)]:
        add(region, None)
    while len(finished) + len(heap) < count:
        region = heapq.heappop(heap)[3]
        for half, sums in moments.split(region):
            add(half, sums)
    return sorted(finished + [entry[3] for entry in heap], key=lambda r: (r[1], r[0]))


class RegionVariance:
    """The variance's moments of regions, from per-column and per-row profiles of the energy."""

    def __init__(self, energy_map):
        self.energy_map = energy_map
        height, width = energy_map.height, energy_map.width
        theta = row_polar_angles(height)
        # Coordinates centred on the image (|phi| < pi, |polar| < pi/2) keep the moments
        # small, so that E*x^2 - (E*x)^2/E loses as little as possible to cancellation.
        self.phi = column_azimuths(width)
        self.polar = theta - np.pi / 2.0
        self.sin_squared = np.sin(theta) ** 2
        self.row_weights = np.stack([np.ones(height), self.polar, self.polar ** 2, self.sin_squared])
        self.column_weights = np.stack([np.ones(width), self.phi, self.phi ** 2], axis=1)
        self.profiles = {}  # region -> [moments per column or None, moments per row or None]
        total = energy_map.region_energy(0, 0, width, height)
        self.energy_floor = NOISE * total
        self.variance_floor = NOISE * total * np.pi ** 2

    def column_moments(self, region):
        """6 x (x1 - x0): the moments of each column of the region, in _variance's order:
        E, E*polar, E*polar^2, E*s, E*s*phi, E*s*phi^2 (polar = theta - pi/2, s = sin^2 theta)."""
        kept = self.profiles.setdefault(region, [None, None])
        if kept[0] is None:
            x0, x1 = region[0], region[2]
            energy, polar, polar_squared, weight = self.energy_map.column_profile(*region, self.row_weights)
            phi = self.phi[x0:x1]
            kept[0] = np.stack([energy, polar, polar_squared, weight, weight * phi, weight * phi * phi])
        return kept[0]

    def row_moments(self, region):
        """6 x (y1 - y0): the moments of each row of the region, in _variance's order."""
        kept = self.profiles.setdefault(region, [None, None])
        if kept[1] is None:
            y0, y1 = region[1], region[3]
            energy, phi, phi_squared = self.energy_map.row_profile(*region, self.column_weights).T
            polar, weight = self.polar[y0:y1], self.sin_squared[y0:y1]
            kept[1] = np.stack([energy, energy * polar, energy * polar * polar, energy * weight, phi * weight,
                                phi_squared * weight])
        return kept[1]

    def variance_and_energy(self, region, sums=None):
        """The region's variance and energy, each 0 when below rounding noise; ``sums``: its
        six moments where known (from its parent's cut)."""
        if sums is None:
            sums = self.column_moments(region).sum(axis=1)
        variance = float(self._variance(sums[:, None])[0])
        energy = float(sums[0])
        return (variance if variance > self.variance_floor else 0.0,
                energy if energy > self.energy_floor else 0.0)

    def best_split(self, region):
        """The two halves of the cut with the least total variance."""
        return tuple(half for half, _ in self.split(region))

    def split(self, region):
        """((half, its six moments), (other half, its moments)) of the cut with the least
        total variance.

        Cuts within rounding noise of the least (all of them, in a black region) are
        ties; ties go to the region's longest side, then to the cut nearest its middle.
        """
        x0, y0, x1, y1 = region
        columns, rows = self.column_moments(region), self.row_moments(region)
        axes = [(True, _cumulative(columns), x1 - x0), (False, _cumulative(rows), y1 - y0)]
        if not cuts_across_columns(self.energy_map, region):
            axes.reverse()
        costs = {between_columns: self._split_costs(cumulative) for between_columns, cumulative, _ in axes}
        least = min(cost.min() for cost in costs.values() if cost.size)
        for between_columns, cumulative, length in axes:
            tied = np.flatnonzero(costs[between_columns] <= least + self.variance_floor)
            if tied.size:
                offset = 1 + int(tied[np.argmin(np.abs(tied + 1 - length / 2.0))])
                break
        before, total = cumulative[:, offset], cumulative[:, -1]
        self.forget(region)
        if between_columns:
            halves = (x0, y0, x0 + offset, y1), (x0 + offset, y0, x1, y1)
            along, across, kept_index = (columns[:, :offset], columns[:, offset:]), rows, 0
        else:
            halves = (x0, y0, x1, y0 + offset), (x0, y0 + offset, x1, y1)
            along, across, kept_index = (rows[:, :offset], rows[:, offset:]), columns, 1
        # The profile across the cut: summed for the smaller half, the parent's less that for the other.
        smaller = 0 if 2 * offset <= length else 1
        own = (self.row_moments if between_columns else self.column_moments)(halves[smaller])
        for index, half in enumerate(halves):
            profiles = [None, None]
            profiles[kept_index] = along[index]
            profiles[1 - kept_index] = own if index == smaller else across - own
            self.profiles[half] = profiles
        return (halves[0], before), (halves[1], total - before)

    def forget(self, region):
        self.profiles.pop(region, None)

    def _split_costs(self, cumulative):
        """``cumulative``: moments (6 x boundaries) before each boundary, 0 first, total last."""
        before = cumulative[:, 1:-1]
        after = cumulative[:, -1:] - before
        return self._variance(before) + self._variance(after)

    @staticmethod
    def _variance(sums):
        """Variance about the best centre of regions whose moments are the columns of ``sums``."""
        energy, polar, polar_squared, azimuth_weight, phi, phi_squared = sums
        with np.errstate(divide="ignore", invalid="ignore"):
            polar_spread = np.where(energy > 0.0, polar_squared - polar * polar / energy, 0.0)
            phi_spread = np.where(azimuth_weight > 0.0, phi_squared - phi * phi / azimuth_weight, 0.0)
        return np.maximum(polar_spread, 0.0) + np.maximum(phi_spread, 0.0)


def _cumulative(moments):
    """Moments (6 x n) before each of the n + 1 boundaries, 0 first and the total last."""
    cumulative = np.zeros((moments.shape[0], moments.shape[1] + 1))
    np.cumsum(moments, axis=1, out=cumulative[:, 1:])
    return cumulative
