"""The conversion of a light into USD's and glTF's numbers: every format multiplies back to rgb."""

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from addon.core.light_units import (LUMENS_PER_WATT, angle_degrees, blender_to_gltf, gltf_intensity_color,
                                    quaternion_z_to, usd_intensity_exposure_color)

channels = st.floats(0.0, 1e4, allow_subnormal=False)
rgbs = st.tuples(channels, channels, channels)
unit_vectors = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: np.linalg.norm(v) > 1e-3).map(lambda v: tuple(np.array(v) / np.linalg.norm(v)))
directions = st.one_of(unit_vectors, st.sampled_from([(0, 0, 1), (0, 0, -1), (1, 0, 0), (0, -1, 0)]))


def rotate(quaternion, vector):
    """v' = q v q*, written out for a unit quaternion (w, x, y, z)."""
    w, axis = quaternion[0], np.array(quaternion[1:])
    vector = np.asarray(vector, np.float64)
    return vector + 2.0 * w * np.cross(axis, vector) + 2.0 * np.cross(axis, np.cross(axis, vector))


@given(rgbs)
def test_usd_intensity_is_luminance_and_times_color_gives_rgb(rgb):
    intensity, exposure, color = usd_intensity_exposure_color(rgb)
    intensity = np.ldexp(intensity, exposure)  # as UsdLux reads it
    assert np.isclose(intensity, 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2], rtol=1e-12, atol=1e-300)
    if intensity > 0:
        np.testing.assert_allclose(intensity * np.array(color), rgb, rtol=1e-12, atol=1e-300)
    else:
        assert color == (1.0, 1.0, 1.0)


FLOAT32_LARGEST, FLOAT32_SMALLEST_NORMAL = 3.4028234663852886e38, 2.0 ** -126  # IEEE 754 binary32


@given(st.floats(1e-300, 1e300), st.sampled_from([0.0, 0.5, np.pi]))
def test_usd_exposure_keeps_every_intensity_a_full_precision_float32(scale, angle):
    """UsdLux: intensity x 2^exposure; USD keeps both in float32. Where the Strength fits a float32's
    normal range the exposure is 0 and the intensity that Strength; beyond, the exposure is a whole
    power of two and the intensity lies in [0.5, 1): stored as float32, both read back to float32
    precision. The Strength is worked out here: luminance times the cone's mean cosine."""
    rgb = scale * np.array([0.3, 1.1, 0.05])
    strength = (0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]) * (1 + np.cos(angle / 2)) / 2
    intensity, exposure, color = usd_intensity_exposure_color(rgb, angle)
    assert exposure == int(exposure)
    if FLOAT32_SMALLEST_NORMAL <= strength <= FLOAT32_LARGEST:
        assert exposure == 0 and np.isclose(intensity, strength, rtol=1e-15, atol=0)
    else:
        assert 0.5 <= intensity < 1.0 and np.isclose(intensity * 2.0 ** exposure, strength, rtol=1e-15, atol=0)
    stored = float(np.float32(intensity)) * 2.0 ** float(np.float32(exposure))
    assert np.isclose(stored, strength, rtol=2 ** -23, atol=0)


@given(rgbs)
def test_gltf_color_fits_the_schema_and_lux_over_683_times_color_gives_rgb(rgb):
    lux, color = gltf_intensity_color(rgb)
    assert all(0.0 <= c <= 1.0 for c in color)
    if max(rgb) > 0:
        assert max(color) == 1.0 and np.isclose(lux, 683.0 * max(rgb), rtol=1e-15)
        np.testing.assert_allclose(lux / 683.0 * np.array(color), rgb, rtol=1e-12, atol=1e-300)
    else:
        assert lux == 0.0 and color == (1.0, 1.0, 1.0)
    assert LUMENS_PER_WATT == 683.0


@given(directions)
@example((0.0, 3.387390313040884e-161, -1.0))  # squaring the tiny axis would underflow
def test_quaternion_takes_plus_z_to_the_direction(direction):
    quaternion = quaternion_z_to(direction)
    assert np.isclose(np.linalg.norm(quaternion), 1.0, atol=1e-12)
    np.testing.assert_allclose(rotate(quaternion, (0, 0, 1)), direction, atol=1e-9)
    np.testing.assert_allclose(rotate(quaternion, (0, 0, -1)), -np.array(direction), atol=1e-9)


def test_gltf_axes_are_blenders_turned_y_up_without_a_mirror():
    matrix = np.array([blender_to_gltf(axis) for axis in np.eye(3)]).T
    assert np.isclose(np.linalg.det(matrix), 1.0)
    assert blender_to_gltf((0, 0, 1)) == (0, 1, 0)  # up is +Y
    assert blender_to_gltf((0, -1, 0)) == (0, 0, 1)  # Blender's front view looks along +Y: glTF's +Z faces it


def test_angle_degrees_is_the_full_diameter():
    assert np.isclose(angle_degrees(np.pi / 2), 90.0) and angle_degrees(0.0) == 0.0


def test_single_precision_inputs_are_computed_in_double():
    """float32 arrays are taken at their exact values and worked on in float64: a float32
    luminance, colour or normalisation would be off by about 1e-8."""
    rgb32 = np.array([0.1, 0.7, 0.3], np.float32)
    rgb = rgb32.astype(np.float64)  # the same numbers, exactly
    luminance = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
    intensity, _, color = usd_intensity_exposure_color(rgb32)
    assert np.isclose(intensity, luminance, rtol=1e-15, atol=0)
    np.testing.assert_allclose(color, rgb / luminance, rtol=1e-15, atol=0)
    lux, color = gltf_intensity_color(rgb32)
    assert lux == 683.0 * rgb[1]
    np.testing.assert_allclose(color, rgb / rgb[1], rtol=1e-15, atol=0)
    direction32 = np.array([0.3, -0.5, 0.7], np.float32)
    unit = direction32.astype(np.float64) / np.sqrt(np.sum(direction32.astype(np.float64) ** 2))
    np.testing.assert_allclose(rotate(quaternion_z_to(direction32), (0, 0, 1)), unit, rtol=0, atol=1e-15)


def test_quaternion_normalises_a_direction_of_any_length():
    for direction, unit in [((0.0, 3.0, 4.0), (0.0, 0.6, 0.8)), ((-6.0, 0.0, -8.0), (-0.6, 0.0, -0.8)),
                            ((0.0, 0.0, 0.25), (0.0, 0.0, 1.0)), ((1e-3, 0.0, 0.0), (1.0, 0.0, 0.0))]:
        quaternion = quaternion_z_to(direction)
        assert np.isclose(np.linalg.norm(quaternion), 1.0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(rotate(quaternion, (0, 0, 1)), unit, rtol=0, atol=1e-15)


def test_quaternion_keeps_the_small_tilt_of_directions_near_the_poles():
    """Within 1e-4 of +Z or -Z the light's sideways component is tiny; the rotation must keep it to
    its last digits (rotating +Z gives 2 w (q_y, -q_x) there, which loses nothing), not to the
    1e-16 of the component along Z. 1 + z near -Z, or (x² + y²) / (1 - z) near +Z, would lose them."""
    for direction in [(3e-10, -4e-10, -1.0), (1e-5, 2e-5, -1.0), (-2e-7, 0.0, -1.0),
                      (3e-5, -4e-5, 1.0), (1.2e-4, 7e-5, 1.0 - 1e-8), (0.0, 1e-9, 1.0)]:
        unit = np.array(direction) / np.sqrt(np.sum(np.square(direction)))
        rotated = rotate(quaternion_z_to(direction), (0, 0, 1))
        for axis in (0, 1):
            assert np.isclose(rotated[axis], unit[axis], rtol=1e-12, atol=0), (direction, rotated, unit)
        assert np.isclose(rotated[2], unit[2], rtol=0, atol=1e-15)
