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

Every term is a rectangle sum of E, E*theta, E*theta^2, E*s, E*s*phi and E*s*phi^2
(s = sin^2 theta), so with their summed-area tables a candidate cut costs O(1) and all
candidates of a region are scored with a few vector operations over its prefix sums.
E's table is the energy map's; the five others are float64 (the variance is a small
difference of large sums): 40 bytes per pixel, 3.3x the float32 image, which puts the
method's peak extra memory at about 4.3x the image against the median cut's 1.1x.
"""

import heapq

import numpy as np

from .energy import accumulate_down_columns, row_prefix_sums
from .median_cut import cuts_across_columns
from .parallel import in_threads
from .sphere import column_azimuths, row_polar_angles

# Values below this fraction of the probe's total (energy, or energy x squared radians)
# are rounding noise of the summed-area tables, not light.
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

    def add(region):
        nonlocal order
        x0, y0, x1, y1 = region
        if (x1 - x0) * (y1 - y0) == 1:
            finished.append(region)
            return
        variance, energy = moments.variance_and_energy(region)
        heapq.heappush(heap, (-variance, -energy, order, region))
        order += 1

    for region in initial_regions or [(0, 0, energy_map.width, energy_map.height)]:
        add(region)
    while len(finished) + len(heap) < count:
        region = heapq.heappop(heap)[3]
        for half in moments.best_split(region):
            add(half)
    return sorted(finished + [entry[3] for entry in heap], key=lambda r: (r[1], r[0]))


class RegionVariance:
    """Summed-area tables of the variance's moments, and the O(1) queries built on them."""

    def __init__(self, energy_map):
        self.energy_map = energy_map
        height, width = energy_map.height, energy_map.width
        theta = row_polar_angles(height)
        # Coordinates centred on the image (|phi| < pi, |polar| < pi/2) keep the moments
        # small, so that E*x^2 - (E*x)^2/E loses as little as possible to cancellation.
        phi = column_azimuths(width)
        polar = theta - np.pi / 2.0
        sin_squared = np.sin(theta) ** 2
        energy = energy_map.energy

        def azimuth_table(weights):
            return accumulate_down_columns(row_prefix_sums(energy, weights), sin_squared)

        builds = (lambda: row_weighted_tables(energy_map.table, (polar, polar * polar, sin_squared)),
                  lambda: azimuth_table(phi), lambda: azimuth_table(phi * phi))
        (polar_table, polar_squared_table, azimuth_weight_table), phi_table, phi_squared_table = in_threads(
            lambda build: build(), builds)
        # The moments, in the order _variance unpacks them: E, E*polar, E*polar^2,
        # E*s, E*s*phi, E*s*phi^2 (polar = theta - pi/2, s = sin^2 theta).
        self.tables = (energy_map.table, polar_table, polar_squared_table,
                       azimuth_weight_table, phi_table, phi_squared_table)
        total = energy_map.region_energy(0, 0, width, height)
        self.energy_floor = NOISE * total
        self.variance_floor = NOISE * total * np.pi ** 2

    def variance_and_energy(self, region):
        """The region's variance and energy, each 0 when below rounding noise."""
        x0, y0, x1, y1 = region
        sums = np.array([t[y1, x1] - t[y0, x1] - t[y1, x0] + t[y0, x0] for t in self.tables])
        variance = float(self._variance(sums[:, None])[0])
        energy = float(sums[0])
        return (variance if variance > self.variance_floor else 0.0,
                energy if energy > self.energy_floor else 0.0)

    def best_split(self, region):
        """The two halves of the cut with the least total variance.

        Cuts within rounding noise of the least (all of them, in a black region) are
        ties; ties go to the region's longest side, then to the cut nearest its middle.
        """
        x0, y0, x1, y1 = region
        axes = [(True, self._column_cut_costs(region), x1 - x0), (False, self._row_cut_costs(region), y1 - y0)]
        if not cuts_across_columns(self.energy_map, region):
            axes.reverse()
        least = min(costs.min() for _, costs, _ in axes if costs.size)
        for between_columns, costs, length in axes:
            tied = np.flatnonzero(costs <= least + self.variance_floor)
            if tied.size:
                offset = 1 + int(tied[np.argmin(np.abs(tied + 1 - length / 2.0))])
                break
        if between_columns:
            return (x0, y0, x0 + offset, y1), (x0 + offset, y0, x1, y1)
        return (x0, y0, x1, y0 + offset), (x0, y0 + offset, x1, y1)

    def _column_cut_costs(self, region):
        """Total variance of the halves for every cut between columns x0+1 .. x1-1."""
        x0, y0, x1, y1 = region
        bands = np.array([t[y1, x0:x1 + 1] - t[y0, x0:x1 + 1] for t in self.tables])
        return self._split_costs(bands - bands[:, :1])

    def _row_cut_costs(self, region):
        """Total variance of the halves for every cut between rows y0+1 .. y1-1."""
        x0, y0, x1, y1 = region
        bands = np.array([t[y0:y1 + 1, x1] - t[y0:y1 + 1, x0] for t in self.tables])
        return self._split_costs(bands - bands[:, :1])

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


def row_weighted_tables(table, row_weights):
    """Summed-area tables of E * w(row) for each w of ``row_weights``, from E's ``table``.

    Row y's prefix sums are the difference of the table's rows y+1 and y, so no second
    pass along the rows is needed; the difference carries the table's own rounding
    (about 1e-16 of the total energy), no more.
    """
    tables = [np.empty_like(table) for _ in row_weights]
    for weighted in tables:
        weighted[0] = 0.0
    row_sums = np.empty(table.shape[1])
    for row in range(1, table.shape[0]):
        np.subtract(table[row], table[row - 1], out=row_sums)
        for weighted, weights in zip(tables, row_weights):
            np.multiply(row_sums, weights[row - 1], out=weighted[row])
            np.add(weighted[row], weighted[row - 1], out=weighted[row])
    return tables
