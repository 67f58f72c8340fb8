"""One light, every format: how a light-list light becomes the numbers each format stores.

A light's ``rgb`` is the irradiance (W/m² per channel when the probe's pixels are radiance in
W·m⁻²·sr⁻¹) that it delivers to a surface facing it. Every format stores it so that its own
renderer multiplies back to the same ``rgb``; only how the product is split differs:

    light-list JSON, Blender sun   strength = Y(rgb)  (Rec. 709 luminance)     color = rgb / strength
    USD UsdLuxDistantLight         inputs:intensity × 2^inputs:exposure        inputs:color = rgb / Y(rgb)
                                     = Y(rgb) × c
      (inputs:normalize = true: intensity × color is the irradiance at normal incidence whatever
       the angle, as a Blender sun's Strength is; c = (1 + cos(angle/2)) / 2 is the cone's mean
       cosine, 1 for a hard light, so that the cone's light summed over directions is rgb, as
       lights.sun_strength gives a Blender sun. USD keeps all three in single precision: the
       exposure is 0 and the intensity Y(rgb) × c itself wherever a float32 holds that to full
       precision, else a power of two that brings the intensity into [0.5, 1), exactly)
    glTF KHR_lights_punctual       intensity = 683 lm/W × max(rgb)  (lux)      color = rgb / max(rgb)
      (directional; color must lie in [0, 1], so it is scaled by its largest channel;
       intensity × color / 683 = rgb, as Blender's glTF importer reads it in its default
       "Standard" lighting mode: sun strength = lux / 683, colour = color)

A black light gets color (1, 1, 1) and intensity 0. A sun's size: USD ``inputs:angle`` is the
full angular diameter in degrees, degrees(``sun_angle``), the angle the sun has under the light
list's ``sun_angle_rule``; glTF has no sun size (it is kept in extras). The ``*_read_back``
functions give the rgb a reader multiplies back from a format's numbers, stored as the format
stores them: light_formats checks with them that a format holds every light before writing it.

Orientation: both formats light along a node's local −Z, so a light is the rotation that takes
+Z to its ``direction`` (the shortest arc; a distant light has no roll). USD is written Z-up like
Blender. glTF is Y-up: a Blender vector (x, y, z) is (x, z, −y) there, the axis change Blender's
glTF exporter and importer make.
"""

import math

import numpy as np

from .color import luminance
from .lights import sun_strength
from .sphere import cone_mean_cosine

LUMENS_PER_WATT = 683.0  # Blender's glTF add-on: PBR_WATTS_TO_LUMENS
FLOAT32_FULL_PRECISION = (float(np.finfo(np.float32).tiny), float(np.finfo(np.float32).max))  # the normal range


def usd_intensity_exposure_color(rgb, angle=0.0):
    """(inputs:intensity, inputs:exposure, inputs:color) of a UsdLuxDistantLight with inputs:normalize
    true and inputs:angle ``angle`` (radians, full diameter): intensity × 2^exposure is the sun's
    Strength, with exposure 0 wherever a float32 holds that Strength to full precision."""
    rgb = np.asarray(rgb, np.float64)
    strength = float(luminance(rgb))
    intensity, exposure = sun_strength(strength, angle), 0
    smallest, largest = FLOAT32_FULL_PRECISION
    if intensity != 0.0 and not smallest <= intensity <= largest:
        intensity, exposure = math.frexp(intensity)
    return intensity, exposure, _scaled_color(rgb, strength)


def gltf_intensity_color(rgb):
    """(intensity in lux, color in [0, 1]) of a KHR_lights_punctual directional light."""
    rgb = np.asarray(rgb, np.float64)
    brightest = float(np.max(rgb))
    return LUMENS_PER_WATT * brightest, _scaled_color(rgb, brightest)


def usd_read_back(light):
    """The rgb a UsdLux reader gets back from a light-list light's USD numbers, each a float32:
    intensity × 2^exposure × color, over the cone's mean cosine."""
    intensity, exposure, color = usd_intensity_exposure_color(light["rgb"], light["sun_angle"])
    return _single_precision_product(intensity, color, exposure) / cone_mean_cosine(light["sun_angle"])


def gltf_read_back(light):
    """The rgb a glTF reader gets back from a light-list light's KHR light: intensity / 683 × color."""
    intensity, color = gltf_intensity_color(light["rgb"])
    return intensity / LUMENS_PER_WATT * np.asarray(color)


def blender_sun_read_back(light):
    """The rgb a Blender sun of a light-list light's ``sun_strength`` and ``color`` gives back: Blender
    keeps both in single precision."""
    return _single_precision_product(light["sun_strength"], light["color"]) / cone_mean_cosine(light["sun_angle"])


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


def _single_precision_product(intensity, color, exponent=0):
    """float32(intensity) × float32(color) × 2^exponent, in double: inf or 0 where a float32 cannot hold them."""
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        single = np.float64(np.float32(intensity)) * np.asarray(color, np.float32).astype(np.float64)
        return np.ldexp(single, int(exponent))


def _scaled_color(rgb, scale):
    return tuple(float(c) for c in (rgb / scale if scale > 0.0 else np.ones(3)))
