"""One light, every format: how a light-list light becomes the numbers each format stores.

A light's ``rgb`` is the irradiance (W/m² per channel when the probe's pixels are radiance in
W·m⁻²·sr⁻¹) that it delivers to a surface facing it. Every format stores it so that its own
renderer multiplies back to the same ``rgb``; only how the product is split differs:

    light-list JSON, Blender sun   strength = Y(rgb)  (Rec. 709 luminance)     color = rgb / strength
    USD UsdLuxDistantLight         inputs:intensity = Y(rgb) × c               inputs:color = rgb / Y(rgb)
      (inputs:normalize = true, inputs:exposure 0: intensity × color is the irradiance at normal
       incidence whatever the angle, as a Blender sun's Strength is; c = (1 + cos(angle/2)) / 2 is
       the cone's mean cosine, 1 for a hard light, so that the cone's light summed over directions
       is rgb, as lights.sun_strength gives a Blender sun)
    glTF KHR_lights_punctual       intensity = 683 lm/W × max(rgb)  (lux)      color = rgb / max(rgb)
      (directional; color must lie in [0, 1], so it is scaled by its largest channel;
       intensity × color / 683 = rgb, as Blender's glTF importer reads it in its default
       "Standard" lighting mode: sun strength = lux / 683, colour = color)

A black light gets color (1, 1, 1) and intensity 0. A sun's size: USD ``inputs:angle`` is the
full angular diameter in degrees, degrees(``sun_angle``), the angle the sun has under the light
list's ``sun_angle_rule``; glTF has no sun size (it is kept in extras).

Orientation: both formats light along a node's local −Z, so a light is the rotation that takes
+Z to its ``direction`` (the shortest arc; a distant light has no roll). USD is written Z-up like
Blender. glTF is Y-up: a Blender vector (x, y, z) is (x, z, −y) there, the axis change Blender's
glTF exporter and importer make.
"""

import numpy as np

from .color import luminance
from .lights import sun_strength

LUMENS_PER_WATT = 683.0  # Blender's glTF add-on: PBR_WATTS_TO_LUMENS


def usd_intensity_color(rgb, angle=0.0):
    """(inputs:intensity, inputs:color) of a UsdLuxDistantLight with inputs:normalize true and
    inputs:angle ``angle`` (radians, full diameter)."""
    rgb = np.asarray(rgb, np.float64)
    strength = float(luminance(rgb))
    return sun_strength(strength, angle), _scaled_color(rgb, strength)


def gltf_intensity_color(rgb):
    """(intensity in lux, color in [0, 1]) of a KHR_lights_punctual directional light."""
    rgb = np.asarray(rgb, np.float64)
    brightest = float(np.max(rgb))
    return LUMENS_PER_WATT * brightest, _scaled_color(rgb, brightest)


def angle_degrees(angle):
    """USD's inputs:angle (full angular diameter, degrees) of a light's ``angle`` (radians)."""
    return float(np.degrees(angle))


def quaternion_z_to(direction):
    """Unit quaternion (w, x, y, z) of the shortest rotation taking +Z to ``direction`` (normalised
    first, in double precision whatever its dtype)."""
    direction = np.asarray(direction, np.float64)
    x, y, z = direction / np.linalg.norm(direction)
    # w = 1 + Z.d, axis Z x d: half the angle, once normalised; near -Z, 1 + z is taken as
    # (x^2 + y^2) / (1 - z), which keeps the digits 1 + z would cancel away
    w = 1.0 + z if z >= 0.0 else (x * x + y * y) / (1.0 - z)
    quaternion = np.array([w, -y, x, 0.0])
    largest = np.max(np.abs(quaternion))
    if largest == 0.0:
        return 0.0, 1.0, 0.0, 0.0  # d = -Z exactly: half a turn about X
    quaternion /= largest  # first, so that squaring tiny components near -Z cannot underflow
    return tuple(float(c) for c in quaternion / np.linalg.norm(quaternion))


def blender_to_gltf(vector):
    """A Blender (Z-up) vector in glTF's Y-up axes: (x, y, z) -> (x, z, -y)."""
    x, y, z = (float(c) for c in vector)
    return x, z, -y


def _scaled_color(rgb, scale):
    return tuple(float(c) for c in (rgb / scale if scale > 0.0 else np.ones(3)))
