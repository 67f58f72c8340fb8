"""How well a light set reproduces its probe's diffuse lighting, without rendering.

For a fixed, even spread of normals n over the sphere, the probe's irradiance
E(n) = sum L * dw * max(0, n . w) is compared with the lights', sum strength * max(0, n . d).
Both are luminance (Rec. 709 Y of the rgb sums, which is linear, so per-channel sums need
not be kept), and both are taken in the probe's image frame: the lights' world
directions are turned back through the lookup matrix, so a rotated extraction scores the
same as an unrotated one.

Error definition: err(n) = (E_lights(n) - E_probe(n)) / mean over normals of E_probe.
Dividing by the mean rather than by each E_probe(n) keeps normals that face an almost
black hemisphere (the ground side of a sky probe, the dark side of a studio) from
turning a tiny absolute difference into a huge ratio; ``rms`` and ``max`` are the root
mean square and the largest |err(n)|.

Irradiance is smooth, so the probe side is evaluated on a coarse grid of at most
128 x 64 cells that tiles the image; each cell keeps the exact sum of its pixels'
Y * dw * w, so n . (that sum) is the cell's exact irradiance wherever the whole cell
faces n (only cells that straddle a normal's horizon are approximated). It is computed
once per probe (``ProbeIrradiance``); the add-on keeps it between runs (pipeline.DerivedWorld).
"""

import threading

import numpy as np

from .color import luminance
from .parallel import in_threads
from .sphere import column_azimuths, euler_xyz_matrix, row_polar_angles, row_solid_angles

NORMAL_COUNT = 1000
GRID_WIDTH, GRID_HEIGHT = 128, 64
CHUNK_PIXELS = 1 << 15  # pixels converted to float64 at a time: their 768 KB stay in cache
CELLS_PER_STEP = 2048  # normals x cells per step: 16 MB


def fibonacci_normals(count=NORMAL_COUNT):
    """``count`` unit vectors spread evenly over the sphere (a Fibonacci spiral), deterministic."""
    k = np.arange(count, dtype=np.float64)
    z = 1.0 - (2.0 * k + 1.0) / count
    phi = k * np.pi * (3.0 - np.sqrt(5.0))
    ring = np.sqrt(1.0 - z * z)
    return np.stack([ring * np.cos(phi), ring * np.sin(phi), z], axis=1)


class ProbeIrradiance:
    """The probe's irradiance (luminance, image frame, strength 1) at fixed normals, from
    the probe's ``radiance`` or from ``cells`` that already hold its coarse sums (filled
    while the lights were summed: one float64 sweep over the image then serves both)."""

    def __init__(self, radiance=None, normal_count=NORMAL_COUNT, cells=None):
        self.normals = fibonacci_normals(normal_count)
        cell_vectors = cells.vectors() if cells is not None else coarse_direction_sums(radiance)
        self.irradiance = cell_irradiance(cell_vectors, self.normals)


def cell_irradiance(vectors, normals):
    """sum over cells of max(0, n . v) at each normal: (normals,) for (cells, 3) vectors, CELLS_PER_STEP
    cells at a time (normals x cells at once would be 65 MB)."""
    total = np.zeros(len(normals))
    for start in range(0, len(vectors), CELLS_PER_STEP):
        facing = normals @ vectors[start:start + CELLS_PER_STEP].T
        total += np.maximum(facing, 0.0, out=facing).sum(axis=1)
    return total


class CoarseCells:
    """sum Y * dw * w over each cell of a grid of at most grid_width x grid_height cells
    tiling an H x W image, accumulated from float64 luminance rows given in any order, from
    any thread.

    Pixel directions separate into a row factor (sin theta, cos theta, times dw) and a
    column factor (cos phi, sin phi), so each band of rows is collapsed onto its columns, and
    the columns by a segmented sum at the end. A band's rows are gathered until it is whole
    and collapsed in one product: its sums are then the same bits however the rows were cut
    into pieces, in whichever order and on however many threads they came (summing pieces
    as they arrive would round differently from run to run).
    """

    def __init__(self, height, width, grid_width=GRID_WIDTH, grid_height=GRID_HEIGHT):
        self.row_edges = np.linspace(0, height, min(grid_height, height) + 1).round().astype(np.int64)
        self.column_edges = np.linspace(0, width, min(grid_width, width) + 1).round().astype(np.int64)
        theta, self.phi = row_polar_angles(height), column_azimuths(width)
        solid_angle = row_solid_angles(height, width)
        self.row_factors = np.stack([solid_angle * np.sin(theta), solid_angle * np.cos(theta)])
        self.ring_and_axial = np.zeros((len(self.row_edges) - 1, 2, width))
        self.rows_missing = np.diff(self.row_edges)
        self.band_rows = {}  # band: its luminance rows so far (float64), until it is whole
        self.lock = threading.Lock()

    def add(self, start, luminance_rows):
        """Rows start .. start + len(luminance_rows) of the image's luminance (float64, H x W),
        each row given once."""
        stop = start + len(luminance_rows)
        first = int(np.searchsorted(self.row_edges, start, side="right")) - 1
        for band in range(first, len(self.row_edges) - 1):
            top, bottom = self.row_edges[band], self.row_edges[band + 1]
            low, high = max(start, top), min(stop, bottom)
            if low >= high:
                break
            with self.lock:
                if band not in self.band_rows:
                    self.band_rows[band] = np.empty((bottom - top, luminance_rows.shape[1]))
                rows = self.band_rows[band]
            rows[low - top:high - top] = luminance_rows[low - start:high - start]
            with self.lock:
                self.rows_missing[band] -= high - low
                whole = self.rows_missing[band] == 0
                if whole:
                    del self.band_rows[band]
            if whole:
                self.ring_and_axial[band] = self.row_factors[:, top:bottom] @ rows

    def vectors(self):
        """(cells, 3) vectors whose length is at most the cell's energy, band by band."""
        if self.rows_missing.any():
            raise ValueError(f"{int(self.rows_missing.sum())} rows of the image were never added")
        ring, axial = self.ring_and_axial[:, 0], self.ring_and_axial[:, 1]
        columns = np.stack([ring * np.cos(self.phi), ring * np.sin(self.phi), axial], axis=-1)
        return np.add.reduceat(columns, self.column_edges[:-1], axis=1).reshape(-1, 3)


def coarse_direction_sums(radiance, grid_width=GRID_WIDTH, grid_height=GRID_HEIGHT):
    """CoarseCells(...).vectors() of ``radiance``, in float64 chunks that stay in cache."""
    height, width = radiance.shape[:2]
    cells = CoarseCells(height, width, grid_width, grid_height)
    rows_per_chunk = max(1, CHUNK_PIXELS // width)
    in_threads(lambda start: cells.add(start, luminance(radiance[start:start + rows_per_chunk].astype(np.float64))),
               range(0, height, rows_per_chunk))
    return cells.vectors()


def irradiance_error(probe_irradiance, light_set, lookup_matrix=None):
    """{"rms": .., "max": ..} of the lights' irradiance error relative to the probe's mean.

    ``lookup_matrix`` is the one given to extract_lights; by default the light set's own
    rotation. Its strength scale applies to the probe too, so the error, a ratio, is taken at
    strength 1: the lights are divided by it rather than the probe multiplied, which would
    overflow (or lose digits) at extreme strengths that the lights themselves still hold.
    """
    if lookup_matrix is None:
        lookup_matrix = euler_xyz_matrix(light_set.rotation_euler_deg)
    directions = np.array([light.direction for light in light_set.lights]) @ np.asarray(lookup_matrix).T
    strengths = np.array([light.strength for light in light_set.lights]) / light_set.strength_scale
    return relative_error(probe_irradiance, np.maximum(probe_irradiance.normals @ directions.T, 0.0) @ strengths)


def relative_error(probe_irradiance, irradiance):
    """{"rms": .., "max": ..} of ``irradiance`` (luminance, strength 1, at the probe's normals) against the
    probe's, relative to the probe's mean: the one definition every approximation is scored by."""
    probe = probe_irradiance.irradiance
    mean = probe.mean()
    error = (irradiance - probe) / mean if mean > 0.0 else irradiance - probe  # a black probe has black lights
    return {"rms": float(np.sqrt(np.mean(error * error))), "max": float(np.abs(error).max())}
