"""Several lat-long maps as one: the radiance a world of mixed or added Backgrounds shows.

A world whose Mix Shaders (constant factor) and Add Shaders join several HDRI Backgrounds
lights the scene with the weighted sum of their radiances, each seen through its own
lookup (Mapping nodes, texture mapping), plus the uniform radiance of any constant-colour
Background. The median cut needs that sum as one image.

- One map and no constant colour: the map itself, its lookup and its weight as the strength
  scale, exactly as before there were mixes (no resampling).
- Otherwise the sum is sampled on the grid of the largest map (most pixels; the first of
  equal ones). Where every map has the same lookup the sum lives in that frame (so a CLI
  --rotation stays the lights' rotation); else in the world frame (lookup identity), each
  map looked up through its own matrix. A map already on that grid in that frame is added
  pixel for pixel. Any other is sampled the way Cycles samples an Environment Texture
  (kernel/device/cpu/image.h, extension REPEAT in both directions): Closest takes the texel
  under the point, Linear is bilinear between the four nearest texel centres, Cubic and
  Smart are the uniform cubic B-spline over 4 x 4 texels (Cycles' CPU kernel has no
  separate Smart). Each pixel is the solid-angle weighted mean of 2 x 2 samples over its
  footprint, so that it holds the light of its patch of sky, not of one point of it.
- Sampling on another grid still moves a little light (measured on Poly Haven's noon_grass,
  turned by (23, 41, 7) degrees at its own size: 3.4 % of its energy with one sample per
  pixel, 0.3 % with 2 x 2, Linear), so each resampled map is then scaled, per channel, to
  the energy sum L * dw of its own pixels as the world sees them: the same total it gives
  alone. The combined map's energy is the weighted sum of the maps' energies (plus the
  constant's) to float32 rounding, 1e-5 relative.
"""

from dataclasses import dataclass, field

import numpy as np

from .mapping import world_radiance
from .probe import ProbeError
from .parallel import in_threads
from .sphere import direction_from_angles, row_solid_angles

INTERPOLATIONS = ("Linear", "Closest", "Cubic", "Smart")  # an Environment Texture's interpolation menu
SUPERSAMPLES = 2  # samples per pixel along each axis when resampling
CHUNK_PIXELS = 1 << 16  # samples taken at a time: bounds the memory of the gathers
FLOAT32_NORMAL = (float(np.finfo(np.float32).tiny), float(np.finfo(np.float32).max))  # full precision


@dataclass(frozen=True)
class MapSource:
    """One lat-long map in a world: validated radiance (H x W x 3 float32, row 0 at the top),
    its weight (Background strength times Mix factors), the matrix taking world directions
    to its lookup directions, and its texture's interpolation."""

    radiance: np.ndarray
    weight: float
    lookup_matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    interpolation: str = "Linear"


@dataclass(frozen=True)
class WorldMap:
    """What the median cut splits: radiance as the world sees it (solid-angle weighted for a
    non-uniform scale), the lookup matrix to place its lights with, and the strength scale."""

    radiance: np.ndarray
    lookup_matrix: np.ndarray
    strength_scale: float


def mix_world_maps(sources, constant_rgb=(0.0, 0.0, 0.0)):
    """The WorldMap of ``sources`` (MapSource) summed with a uniform ``constant_rgb`` radiance."""
    sources = list(sources)
    constant = np.asarray(constant_rgb, np.float64)
    _check(sources, constant)
    if len(sources) == 1 and not constant.any():
        source = sources[0]
        lookup = np.asarray(source.lookup_matrix, np.float64)
        return WorldMap(world_radiance(source.radiance, lookup), lookup, float(source.weight))
    lookups = [np.asarray(source.lookup_matrix, np.float64) for source in sources]
    frame = lookups[0] if all(np.array_equal(lookup, lookups[0]) for lookup in lookups) else np.eye(3)
    height, width = max((source.radiance.shape[:2] for source in sources), key=lambda shape: shape[0] * shape[1])
    to_frame = np.linalg.inv(frame)
    combined = np.zeros((height, width, 3), np.float32)
    for index, source in enumerate(sources, 1):  # mixed in single precision: each weight must be a float32
        if not FLOAT32_NORMAL[0] <= source.weight <= FLOAT32_NORMAL[1]:
            raise ProbeError(f"the weight of probe {index}, {float(source.weight)!r}, is beyond what single-precision "
                             f"pixels are mixed with ({FLOAT32_NORMAL[0]:.3g} to {FLOAT32_NORMAL[1]:.3g}); use a "
                             "weight nearer 1")
    with np.errstate(over="ignore"):  # refused just below, in one line
        for source, lookup in zip(sources, lookups):
            relative = lookup @ to_frame
            if source.radiance.shape[:2] == (height, width) and np.array_equal(relative, np.eye(3)):
                combined += np.float32(source.weight) * source.radiance
            else:
                combined += np.float32(source.weight) * resample(source.radiance, relative, width, height,
                                                                 source.interpolation)
        combined += constant.astype(np.float32)
    if not np.all(np.isfinite(combined)):
        raise ProbeError("the weighted probes overflow (their radiance times their weight passes 3.4e38); "
                         "use smaller weights")
    return WorldMap(world_radiance(combined, frame), frame, 1.0)


def resample(radiance, lookup_matrix, width, height, interpolation="Linear"):
    """``radiance`` seen through ``lookup_matrix`` on a width x height lat-long grid: each pixel
    the mean of SUPERSAMPLES^2 samples over its footprint, scaled per channel to the energy the
    map gives the world (see the module docstring)."""
    offsets = (np.arange(SUPERSAMPLES) + 0.5) / SUPERSAMPLES
    theta = np.pi * (np.arange(height)[:, None] + offsets[None, :]) / height  # rows x row samples
    phi = np.pi - 2.0 * np.pi * (np.arange(width)[:, None] + offsets[None, :]) / width
    row_weights = np.sin(theta) / np.sin(theta).sum(axis=1, keepdims=True)  # solid angle shares
    rows_per_chunk = max(1, CHUNK_PIXELS // (width * SUPERSAMPLES * SUPERSAMPLES))

    def sample_rows(start):
        stop = min(start + rows_per_chunk, height)
        directions = direction_from_angles(theta[start:stop, :, None, None], phi[None, None, :, :])
        samples = sample_lat_long(radiance, directions.reshape(-1, 3) @ np.asarray(lookup_matrix).T, interpolation)
        samples = samples.reshape(stop - start, SUPERSAMPLES, width, SUPERSAMPLES, 3)
        return np.einsum("rs,rswtc->rwc", row_weights[start:stop], samples) / SUPERSAMPLES

    sampled = np.concatenate(in_threads(sample_rows, range(0, height, rows_per_chunk))).astype(np.float32)
    wanted = energy(world_radiance(radiance, lookup_matrix))
    got = energy(sampled)
    scale = wanted / np.where(got > 0.0, got, np.inf)  # a channel that sampled nothing stays black
    return sampled * scale.astype(np.float32)


def sample_lat_long(radiance, directions, interpolation="Linear"):
    """Radiance (N x 3 float64) of a lat-long map at N directions (need not be unit length),
    interpolated as Cycles' Environment Texture does with ``interpolation``."""
    _check_interpolation(interpolation)
    height, width = radiance.shape[:2]
    x, y, z = np.asarray(directions, np.float64).T
    u = 0.5 - np.arctan2(y, x) / (2.0 * np.pi)
    v = 0.5 + np.arctan2(z, np.hypot(x, y)) / np.pi  # asin of the normalised z, from the bottom row
    columns, column_weights = _taps(u * width, width, interpolation)
    rows, row_weights = _taps((1.0 - v) * height, height, interpolation)  # row 0 is the top here
    texels = radiance.reshape(-1, radiance.shape[2])
    result = np.zeros((u.size, 3))
    for row, row_weight in zip(rows, row_weights):
        for column, column_weight in zip(columns, column_weights):
            result += (row_weight * column_weight)[:, None] * np.take(texels, row * width + column, axis=0)
    return result


def energy(radiance):
    """Per-channel sum of L * dw over a lat-long map, float64."""
    height, width = radiance.shape[:2]
    return np.einsum("i,ijc->c", row_solid_angles(height, width), radiance)  # the solid angles are float64


def _taps(coordinate, size, interpolation):
    """Texel indices and weights along one periodic axis for pixel coordinates (texel
    centres at +1/2): one tap for Closest, two for Linear, four B-spline taps for Cubic/Smart."""
    if interpolation == "Closest":
        return [np.floor(coordinate).astype(np.int64) % size], [np.ones_like(coordinate)]
    shifted = coordinate - 0.5
    first = np.floor(shifted)
    t = shifted - first
    first = first.astype(np.int64)
    if interpolation == "Linear":
        return [first % size, (first + 1) % size], [1.0 - t, t]
    weights = [(1.0 - t) ** 3 / 6.0, (3.0 * t ** 3 - 6.0 * t ** 2 + 4.0) / 6.0,
               (-3.0 * t ** 3 + 3.0 * t ** 2 + 3.0 * t + 1.0) / 6.0, t ** 3 / 6.0]
    return [(first + offset) % size for offset in (-1, 0, 1, 2)], weights


def _check(sources, constant):
    if not sources:
        raise ProbeError("no light probe to turn into lights")
    if constant.shape != (3,) or not np.all(np.isfinite(constant)) or np.any(constant < 0.0):
        raise ProbeError(f"the uniform colour {tuple(constant.tolist())} must be three finite non-negative numbers")
    for index, source in enumerate(sources):
        if not (np.isfinite(source.weight) and source.weight > 0.0):
            raise ProbeError(f"the weight of probe {index + 1} must be a positive finite number, got {source.weight}")
        lookup = np.asarray(source.lookup_matrix, np.float64)
        if lookup.shape != (3, 3) or not np.all(np.isfinite(lookup)) or np.linalg.det(lookup) == 0.0:
            raise ProbeError(f"the lookup matrix of probe {index + 1} must be a finite invertible 3 x 3 matrix")
        _check_interpolation(source.interpolation)


def _check_interpolation(interpolation):
    if interpolation not in INTERPOLATIONS:
        raise ProbeError(f"unknown interpolation {interpolation!r}; choose from {', '.join(INTERPOLATIONS)}")
