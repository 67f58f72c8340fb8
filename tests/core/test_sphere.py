import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from addon.core.sphere import (aim_quaternion, cone_angle, direction_to_pixel, euler_matrix, euler_xyz_matrix,
                               mean_cosine_cone_angle, pixel_direction, row_solid_angles)
from tests.core import oracles

angles = st.floats(-360, 360, allow_nan=False)


@given(st.integers(1, 300), st.integers(1, 600))
def test_pixel_solid_angles_cover_the_sphere(height, width):
    """Midpoint rule in theta: sum of sin(pi (i + 1/2) / H) is exactly 1 / sin(pi / 2H)."""
    total = row_solid_angles(height, width).sum() * width
    assert np.isclose(total, 2 * np.pi * (np.pi / height) / np.sin(np.pi / (2 * height)), rtol=1e-12)
    if height >= 128:
        assert np.isclose(total, 4 * np.pi, rtol=1e-4)


def test_image_centre_looks_along_plus_x_and_top_row_up():
    width, height = 64, 32
    assert np.allclose(pixel_direction(width / 2, height / 2, width, height), (1, 0, 0))
    assert np.allclose(pixel_direction(width / 4, height / 2, width, height), (0, 1, 0))  # u = 1/4 -> +Y
    assert pixel_direction(10, 0.01, width, height)[2] > 0.999


@given(st.floats(0.01, 63.99), st.floats(0.01, 31.99))
def test_direction_to_pixel_inverts_pixel_direction(x, y):
    u, v = direction_to_pixel(pixel_direction(x, y, 64, 32), 64, 32)
    assert np.isclose(v, y, atol=1e-9) and 0.0 <= u <= 64.0  # inside the image
    assert np.isclose((u - x + 32) % 64 - 32, 0, atol=1e-6)


@given(angles, angles, angles)
def test_euler_matrix_is_blenders_xyz_rotation(rx, ry, rz):
    np.testing.assert_allclose(euler_xyz_matrix((rx, ry, rz)), oracles.euler_xyz(rx, ry, rz), atol=1e-12)


def test_euler_matrices_written_out_by_hand():
    """Rx(90): (x, y, z) -> (x, -z, y); Ry(90): -> (z, y, -x); Rz(90): -> (-y, x, z); Ry(-90): -> (-z, y, x).
    X first, then Y, then Z: (90, 90, 90) takes (x, y, z) to (z, y, -x), (90, -90, 90) to (z, -y, x),
    and (30, 0, 0) takes +Y to (0, cos 30, sin 30)."""
    np.testing.assert_allclose(euler_xyz_matrix((90, 90, 90)), [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(euler_xyz_matrix((90, -90, 90)), [[0, 0, 1], [0, -1, 0], [1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(euler_xyz_matrix((30, 0, 0)) @ (0, 1, 0), (0, np.sqrt(3) / 2, 0.5), atol=1e-12)



def test_euler_matrix_defaults_to_blenders_xyz_order():
    np.testing.assert_allclose(euler_matrix(np.radians((30.0, -20.0, 50.0))), oracles.euler_xyz(30.0, -20.0, 50.0),
                               atol=1e-12)


ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@given(angles, angles, angles, st.sampled_from(ORDERS))
def test_euler_matrix_turns_about_each_axis_in_the_order_named(rx, ry, rz, order):
    by_axis = {"X": euler_xyz_matrix((rx, 0, 0)), "Y": euler_xyz_matrix((0, ry, 0)), "Z": euler_xyz_matrix((0, 0, rz))}
    expected = by_axis[order[2]] @ by_axis[order[1]] @ by_axis[order[0]]
    assert np.allclose(euler_matrix(np.radians((rx, ry, rz)), order), expected, atol=1e-12)


@given(angles, angles, angles)
def test_zyx_euler_of_the_negated_angles_inverts_an_xyz_euler(rx, ry, rz):
    xyz = euler_xyz_matrix((rx, ry, rz))
    assert np.allclose(euler_matrix(-np.radians((rx, ry, rz)), "ZYX") @ xyz, np.eye(3), atol=1e-12)


def test_euler_z_90_turns_x_to_y():
    assert np.allclose(euler_xyz_matrix((0, 0, 90)) @ (1, 0, 0), (0, 1, 0))


def test_cone_angle_of_hemisphere_and_sphere():
    assert np.isclose(cone_angle(2 * np.pi), np.pi)
    assert np.isclose(cone_angle(4 * np.pi), 2 * np.pi)
    assert np.isclose(cone_angle(1e-6), 2 * np.sqrt(1e-6 / np.pi), rtol=1e-3)


def test_directions_a_rounding_step_past_a_pole_land_on_its_edge():
    """Normalised vectors can come out a hair longer than 1; they still hit the top or bottom edge."""
    for z, y in ((np.nextafter(1.0, 2.0), 0.0), (np.nextafter(-1.0, -2.0), 32.0)):
        u, v = direction_to_pixel(np.array([0.0, 0.0, z]), 64, 32)
        assert np.isfinite(u) and v == y


def test_float32_angles_and_mean_cosines_are_computed_in_double_precision():
    """Blender stores rotations and many values as float32: the results are those of the same numbers
    in float64 (a float32 cosine or arccos would be off by ~1e-8)."""
    degrees = np.array([30.1, -20.3, 50.7], np.float32)
    expected = oracles.euler_xyz(*degrees.astype(np.float64))
    np.testing.assert_allclose(euler_xyz_matrix(degrees), expected, rtol=0, atol=1e-14)
    radians = np.array([0.5, -0.3, 1.2], np.float32)
    expected = oracles.euler_xyz(*np.degrees(radians.astype(np.float64)))
    np.testing.assert_allclose(euler_matrix(radians), expected, rtol=0, atol=1e-14)
    mean_cosine = np.float32(0.9)
    assert mean_cosine_cone_angle(mean_cosine) == 2.0 * np.arccos(2.0 * float(mean_cosine) - 1.0)


def _rotate(quaternion, vector):
    """v' = q v q* written out for a unit quaternion (w, x, y, z): v + 2 w (u x v) + 2 u x (u x v)."""
    w, u = quaternion[0], np.asarray(quaternion[1:])
    return vector + 2.0 * w * np.cross(u, vector) + 2.0 * np.cross(u, np.cross(u, vector))


@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_aim_quaternion_turns_plus_z_onto_the_direction(x, y, z):
    direction = np.array([x, y, z])
    if np.linalg.norm(direction) < 1e-6:
        return
    quaternion = np.array(aim_quaternion(direction))
    assert np.isclose(np.linalg.norm(quaternion), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(_rotate(quaternion, np.array([0.0, 0.0, 1.0])), direction / np.linalg.norm(direction),
                               rtol=0, atol=1e-14)


def test_aim_quaternion_at_the_poles():
    assert aim_quaternion((0.0, 0.0, 2.0)) == (1.0, 0.0, 0.0, 0.0)
    np.testing.assert_allclose(_rotate(np.array(aim_quaternion((0.0, 0.0, -1.0))), np.array([0.0, 0.0, 1.0])),
                               [0.0, 0.0, -1.0], atol=1e-15)
    near = np.array([1e-9, -2e-9, -1.0])
    np.testing.assert_allclose(_rotate(np.array(aim_quaternion(near)), np.array([0.0, 0.0, 1.0])),
                               near / np.linalg.norm(near), rtol=0, atol=1e-14)
