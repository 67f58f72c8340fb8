"""A sun disc far below a pixel of the world map: where it is, how much light it gives, and how it
goes into the map.

Blender's Sky Texture (Nishita; Single and Multiple Scattering from Blender 5) draws its sun as a
disc about half a degree wide, which carries most of the sky's light. A bake at any sensible
resolution cannot resolve it, so it is measured apart: a small window of the sky around the sun,
rendered at a resolution that resolves the disc, with the disc on and off; the difference,
integrated over the window's solid angles, is its irradiance at normal incidence. It then goes
into the map as one point of light: its energy is shared among the four pixel centres around its
direction by bilinear weights, so that the map's energy grows by exactly that irradiance and the
energy-weighted mean direction of those pixels is the sun's direction to second order.
"""

import numpy as np

from .probe import ProbeError
from .sphere import direction_from_angles, direction_to_pixel, row_solid_angles


def sky_sun_direction(elevation, rotation):
    """Unit direction towards the Sky Texture's sun for its ``sun_elevation`` and ``sun_rotation``
    (radians): rotation 0 puts it towards +Y, growing rotation turns it towards +X (found by rendering
    the sky: the disc's brightest pixel)."""
    return direction_from_angles(np.pi / 2.0 - elevation, np.pi / 2.0 - rotation)


def window_solid_angles(height, width, latitude_range, longitude_span):
    """Solid angle of each row's pixels (height,) of a lat-long window ``latitude_range`` (radians,
    bottom and top) by ``longitude_span`` radians, on a height x width grid."""
    bottom, top = latitude_range
    edges = np.linspace(top, bottom, height + 1)  # row 0 at the top
    return (np.sin(edges[:-1]) - np.sin(edges[1:])) * longitude_span / width


def window_irradiance(radiance, latitude_range, longitude_span):
    """Per-channel sum of L * dw (float64) over a lat-long window's pixels (H x W x 3, row 0 at the top)."""
    height, width = radiance.shape[:2]
    return np.einsum("i,ijc->c", window_solid_angles(height, width, latitude_range, longitude_span),
                     np.asarray(radiance, np.float64))


def window_centroid(radiance, latitude_range, longitude_range):
    """Unit energy-weighted mean direction of a lat-long window's luminance-free sum of channels;
    ``longitude_range`` is the azimuths (radians) of its left and right edges."""
    height, width = radiance.shape[:2]
    bottom, top = latitude_range
    left, right = longitude_range
    latitudes = top + (bottom - top) * (np.arange(height) + 0.5) / height
    azimuths = left + (right - left) * (np.arange(width) + 0.5) / width
    weights = window_solid_angles(height, width, latitude_range, abs(right - left))[:, None] * np.sum(
        np.asarray(radiance, np.float64), axis=2)
    directions = direction_from_angles(np.pi / 2.0 - latitudes[:, None], azimuths[None, :])
    mean = np.einsum("ij,ijk->k", weights, directions)
    return mean / np.linalg.norm(mean)


def add_point_light(radiance, direction, irradiance_rgb):
    """A copy of the lat-long map ``radiance`` (H x W x 3 float32, row 0 at the top) with a point of
    light of ``irradiance_rgb`` (W/m² at normal incidence, per channel) from unit ``direction`` shared
    among the four pixel centres around it (see the module docstring)."""
    irradiance = np.asarray(irradiance_rgb, np.float64)
    direction = np.asarray(direction, np.float64)
    if irradiance.shape != (3,) or not np.all(np.isfinite(irradiance)) or np.any(irradiance < 0.0):
        raise ProbeError(f"a point light's irradiance {tuple(irradiance.tolist())} must be three finite "
                         "non-negative numbers")
    length = np.linalg.norm(direction)
    if direction.shape != (3,) or not np.isfinite(length) or length == 0.0:
        raise ProbeError(f"a point light's direction {tuple(direction.tolist())} must be a finite non-zero vector")
    height, width = radiance.shape[:2]
    x, y = direction_to_pixel(direction / length, width, height)
    column, row = x - 0.5, np.clip(y - 0.5, 0.0, height - 1.0)  # from pixel coordinates to pixel-centre indices
    first_column, first_row = int(np.floor(column)), min(int(np.floor(row)), height - 2) if height > 1 else 0
    s, t = column - first_column, row - first_row
    solid_angles = row_solid_angles(height, width)
    result = np.array(radiance, np.float32, copy=True)
    for row_index, row_weight in ((first_row, 1.0 - t), (min(first_row + 1, height - 1), t)):
        for column_index, column_weight in ((first_column % width, 1.0 - s), ((first_column + 1) % width, s)):
            share = row_weight * column_weight
            if share > 0.0:
                result[row_index, column_index] += (share * irradiance / solid_angles[row_index]).astype(np.float32)
    return result
