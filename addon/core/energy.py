"""Per-pixel light energy of a probe, and the sums over rectangles the cuts are made from.

Energy is luminance times pixel solid angle, so that a region's energy is what it
contributes to irradiance. It is kept as one float32 value per pixel (a third of the
radiance image) and summed in float64 where a cut needs it: a region's profile along one
side (its energy per column, or per row) is one pass over the region's pixels.

Memory rather than a summed-area table: a float64 table of a 16K probe is 1 GB, twice
the energy it sums, and it is not needed - every round of a cut reads each pixel about
once, which costs about what building the table did (docs/measurements.md).

The cumulative energies the median cut asks for are remembered by region (read-only arrays): the
add-on keeps a world's energy map between runs (blender/world_cache.py), and the next cut, with
another light count, asks again for the same regions' - the larger ones, whose passes cost most.
A few MB at most: each round of cuts tiles the image with regions, and a region keeps one side.
"""

import numpy as np

from .color import luminance
from .parallel import bands, in_threads
from .sphere import row_solid_angles

CHUNK_PIXELS = 1 << 16  # float32 pixels converted to float64 per step: they stay in cache
REMEMBERED_CUMULATIVES = 1 << 14  # regions whose cumulative energy is kept; past that, forgotten and begun again


class EnergyMap:
    def __init__(self, radiance):
        height, width = radiance.shape[:2]
        self.height, self.width = height, width
        self.row_solid_angle = row_solid_angles(height, width)
        self.energy = np.empty((height, width), np.float32)
        solid_angle = self.row_solid_angle.astype(np.float32)[:, None]

        def fill(rows):
            np.multiply(luminance(radiance[rows]).astype(np.float32, copy=False), solid_angle[rows],
                        out=self.energy[rows])

        in_threads(fill, bands(height, max(1, height * width // CHUNK_PIXELS)))  # bands that stay in cache
        self.cumulatives = {}  # (axis, region) -> its cumulative energy along that axis

    def region_energy(self, x0, y0, x1, y1):
        return float(self.column_profile(x0, y0, x1, y1).sum())

    def column_profile(self, x0, y0, x1, y1, row_weights=None):
        """Energy of each column of the rectangle (float64); with ``row_weights`` (k x H),
        k profiles of the energy times each weight of its row."""
        block = self.energy[y0:y1, x0:x1]
        if row_weights is None:
            return np.add.reduce(block, axis=0, dtype=np.float64)
        total = np.zeros((row_weights.shape[0], x1 - x0))
        rows_per_chunk = max(1, CHUNK_PIXELS // max(1, x1 - x0))
        for start in range(0, y1 - y0, rows_per_chunk):
            chunk = block[start:start + rows_per_chunk].astype(np.float64)
            total += row_weights[:, y0 + start:y0 + start + len(chunk)] @ chunk
        return total

    def row_profile(self, x0, y0, x1, y1, column_weights=None):
        """Energy of each row of the rectangle (float64); with ``column_weights`` (W x k),
        rows x k profiles of the energy times each weight of its column."""
        block = self.energy[y0:y1, x0:x1]
        if column_weights is None:
            return np.add.reduce(block, axis=1, dtype=np.float64)
        total = np.empty((y1 - y0, column_weights.shape[1]))
        rows_per_chunk = max(1, CHUNK_PIXELS // max(1, x1 - x0))
        for start in range(0, y1 - y0, rows_per_chunk):
            chunk = block[start:start + rows_per_chunk].astype(np.float64)
            total[start:start + len(chunk)] = chunk @ column_weights[x0:x1]
        return total

    def column_cumulative(self, x0, y0, x1, y1):
        """Energy of the rectangle left of each column boundary x0 .. x1 (0 first, total last)."""
        return self._remembered("columns", (x0, y0, x1, y1), self.column_profile)

    def row_cumulative(self, x0, y0, x1, y1):
        """Energy of the rectangle above each row boundary y0 .. y1 (0 first, total last)."""
        return self._remembered("rows", (x0, y0, x1, y1), self.row_profile)

    def _remembered(self, axis, region, profile):
        key = (axis, tuple(int(edge) for edge in region))
        cumulative = self.cumulatives.get(key)
        if cumulative is None:
            cumulative = _cumulative(profile(*region))
            cumulative.flags.writeable = False
            if len(self.cumulatives) >= REMEMBERED_CUMULATIVES:
                self.cumulatives.clear()
            self.cumulatives[key] = cumulative
        return cumulative


def _cumulative(profile):
    cumulative = np.zeros(len(profile) + 1)
    np.cumsum(profile, out=cumulative[1:])
    return cumulative
