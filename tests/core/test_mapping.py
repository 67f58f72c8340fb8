"""The Mapping node / texture mapping maths of addon.core.mapping."""

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.mapping import (
    VECTOR_TYPES, axis_mapping_matrix, following_turn, is_similarity, rig_local_direction, rig_lookup_matrix,
    rotation_comes_first, rotation_euler_degrees, rotation_part, same_direction_map, solid_angle_weights,
    vector_transform_matrix, world_radiance)
from addon.core.probe import ProbeError
from addon.core.sphere import euler_xyz_matrix, row_solid_angles
from tests.core import oracles

angles = st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False)
rotations = st.tuples(angles, angles, angles)
scale_component = st.one_of(st.floats(0.3, 3.0), st.floats(-3.0, -0.3))
scales = st.tuples(scale_component, scale_component, scale_component)
ZERO = (0.0, 0.0, 0.0)


@given(rotations, scales)
def test_texture_type_is_the_inverse_of_point(rotation, scale):
    point = vector_transform_matrix("POINT", ZERO, rotation, scale)
    texture = vector_transform_matrix("TEXTURE", ZERO, rotation, scale)
    np.testing.assert_allclose(texture @ point, np.eye(3), atol=1e-9)


@given(rotations, scales)
def test_normal_type_is_the_inverse_transpose_of_vector(rotation, scale):
    vector = vector_transform_matrix("VECTOR", (5.0, -1.0, 2.0), rotation, scale)  # location ignored
    normal = vector_transform_matrix("NORMAL", (5.0, -1.0, 2.0), rotation, scale)
    np.testing.assert_allclose(normal, np.linalg.inv(vector).T, atol=1e-9)
    np.testing.assert_allclose(vector, vector_transform_matrix("POINT", ZERO, rotation, scale), atol=1e-12)


def test_point_rotation_follows_blender_euler_convention():
    quarter = np.pi / 2
    z_turn = vector_transform_matrix("POINT", ZERO, (0.0, 0.0, quarter), (1, 1, 1))
    np.testing.assert_allclose(z_turn @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # +X turns toward +Y
    x_turn = vector_transform_matrix("POINT", ZERO, (quarter, 0.0, 0.0), (1, 1, 1))
    np.testing.assert_allclose(x_turn @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # +Y turns toward +Z
    xz = vector_transform_matrix("POINT", ZERO, (quarter, 0.0, quarter), (1, 1, 1))
    np.testing.assert_allclose(xz @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # X applied first, then Z
    stretched = vector_transform_matrix("POINT", ZERO, ZERO, (2.0, 3.0, 4.0))
    np.testing.assert_allclose(stretched @ [1, 1, 1], [2, 3, 4])


@pytest.mark.parametrize("vector_type", ["POINT", "TEXTURE"])
def test_location_on_point_or_texture_is_refused(vector_type):
    with pytest.raises(ProbeError, match="non-zero Location"):
        vector_transform_matrix(vector_type, (0.0, 0.1, 0.0), ZERO, (1, 1, 1), name="Mapping")


@pytest.mark.parametrize("location, rotation, scale, what", [
    (ZERO, (float("nan"), 0.0, 0.0), (1, 1, 1), "Rotation"),
    (ZERO, ZERO, (1.0, float("inf"), 1.0), "Scale"),
    ((float("nan"), 0.0, 0.0), ZERO, (1, 1, 1), "Location"),
])
def test_non_finite_values_are_refused(location, rotation, scale, what):
    with pytest.raises(ProbeError, match=f"Mapping 'M': {what} .* is not a finite number"):
        vector_transform_matrix("VECTOR", location, rotation, scale, name="Mapping 'M'")


def test_zero_scale_and_unknown_type_are_refused():
    with pytest.raises(ProbeError, match="zero Scale"):
        vector_transform_matrix("VECTOR", ZERO, ZERO, (1, 0, 1))
    with pytest.raises(ProbeError, match="unknown vector type"):
        vector_transform_matrix("SKEW", ZERO, ZERO, (1, 1, 1))


def test_axis_mapping_permutes_and_refuses_lost_dimensions():
    np.testing.assert_array_equal(axis_mapping_matrix(), np.eye(3))
    np.testing.assert_array_equal(axis_mapping_matrix("Y", "X", "Z") @ [1, 2, 3], [2, 1, 3])
    for axes in (("NONE", "Y", "Z"), ("X", "X", "Z")):
        with pytest.raises(ProbeError, match="drops a dimension"):
            axis_mapping_matrix(*axes)


@given(rotations, st.floats(0.2, 5.0))
def test_rotations_times_uniform_scale_are_similarities(rotation, factor):
    matrix = factor * vector_transform_matrix("POINT", ZERO, rotation, (1, 1, -1))
    assert is_similarity(matrix)
    assert not is_similarity(matrix @ np.diag([1.0, 1.0, 1.5]))


@settings(max_examples=25, deadline=None)
@given(rotations, st.tuples(*[st.floats(0.5, 2.0)] * 3))
def test_solid_angle_weights_cover_the_whole_sphere(rotation, scale):
    width, height = 256, 128
    lookup = vector_transform_matrix("POINT", ZERO, rotation, scale)
    weights = solid_angle_weights(lookup, width, height)
    world_sphere = float(weights.astype(np.float64).sum(axis=1) @ row_solid_angles(height, width))
    assert world_sphere == pytest.approx(4 * np.pi, rel=2e-3)
    if is_similarity(lookup):
        np.testing.assert_allclose(weights, 1.0, rtol=1e-5)


def test_world_radiance_weights_the_poles_of_a_stretched_lookup():
    radiance = np.ones((64, 128, 3), np.float32)
    assert world_radiance(radiance, euler_xyz_matrix((10, 20, 30))) is radiance
    # lookup = S v with S = diag(1, 1, 2) lifts world directions toward the image's poles, so the
    # image's polar caps stand for larger caps of the world (45 degrees up in the image is 26.6 in the world)
    weighted = world_radiance(radiance, np.diag([1.0, 1.0, 2.0]))
    assert weighted[0, 0, 0] > 1.0 > weighted[32, 0, 0]


@given(rotations)
def test_rotation_euler_degrees_round_trips(rotation):
    matrix = euler_xyz_matrix(np.degrees(rotation))
    np.testing.assert_allclose(euler_xyz_matrix(rotation_euler_degrees(3.0 * matrix)), matrix, atol=1e-9)


@pytest.mark.parametrize("pitch", [90.0, -90.0])
def test_rotation_euler_degrees_at_gimbal_lock(pitch):
    matrix = euler_xyz_matrix((30.0, pitch, 40.0))
    np.testing.assert_allclose(euler_xyz_matrix(rotation_euler_degrees(matrix)), matrix, atol=1e-9)


axis_orders = st.permutations(("X", "Y", "Z"))
signs = st.tuples(*[st.sampled_from((1.0, -1.0))] * 3)


def assert_positive_multiple_of_identity(matrix):
    factor = matrix[0, 0]
    assert factor > 0.0
    np.testing.assert_allclose(matrix / factor, np.eye(3), atol=1e-9)


@given(st.sampled_from(VECTOR_TYPES), rotations, st.floats(0.2, 5.0), signs, axis_orders)
def test_following_turn_inverts_every_stage_with_a_uniform_scale(vector_type, rotation, size, sign, axes):
    scale = size * np.asarray(sign)
    axis_matrix = axis_mapping_matrix(*axes)
    stage = vector_transform_matrix(vector_type, ZERO, rotation, scale) @ axis_matrix
    turn = following_turn(vector_type, scale, axis_matrix)
    assert_positive_multiple_of_identity(turn.matrix(rotation) @ stage)
    assert following_turn(vector_type, scale * 2.0, axis_matrix) == turn  # the size never matters


@given(st.sampled_from(VECTOR_TYPES), rotations)
def test_following_turn_only_drives_the_rotation(vector_type, rotation):
    """The constant parts do not depend on the rotation: one turn serves every frame."""
    turn = following_turn(vector_type, (1.0, -1.0, 1.0))
    stage = vector_transform_matrix(vector_type, ZERO, rotation, (1.0, -1.0, 1.0))
    assert_positive_multiple_of_identity(turn.matrix(rotation) @ stage)
    assert turn.rotation_mode == ("XYZ" if vector_type == "TEXTURE" else "ZYX")


def test_non_uniform_scales_cannot_be_followed():
    assert following_turn("POINT", (1.0, 1.0, 1.5)) is None
    assert following_turn("TEXTURE", (2.0, -2.0, 2.0)) is not None


@given(rotations, rotations, st.tuples(*[st.floats(0.5, 2.0)] * 3), st.floats(-1, 1), st.floats(-1, 1),
       st.floats(0.2, 1.0))
def test_rig_local_direction_under_the_rig_matrix_is_the_world_direction(fixed_rotation, turned_rotation,
                                                                          fixed_scale, x, y, z):
    """lookup = F G with F fixed (here non-uniform) and G turned: a rig matrix G^-1 over lamps at
    rig_local_direction gives back every light's world direction M^-1 d."""
    fixed = vector_transform_matrix("POINT", ZERO, fixed_rotation, fixed_scale)
    turned = vector_transform_matrix("POINT", ZERO, turned_rotation, (1.0, 1.0, 1.0))
    lookup = fixed @ turned
    direction = np.linalg.solve(lookup, [x, y, z])
    direction /= np.linalg.norm(direction)
    local = rig_local_direction(direction, lookup, fixed)
    assert np.isclose(np.linalg.norm(local), 1.0)
    world = np.linalg.inv(turned) @ local
    np.testing.assert_allclose(world / np.linalg.norm(world), direction, atol=1e-9)
    assert same_direction_map(rig_lookup_matrix(np.linalg.inv(turned), fixed), lookup)
    np.testing.assert_allclose(rig_local_direction(direction, lookup, np.eye(3)),
                               lookup @ direction / np.linalg.norm(lookup @ direction), atol=1e-12)


def test_same_direction_map_allows_positive_factors_only():
    turn = euler_xyz_matrix((10.0, 20.0, 30.0))
    assert same_direction_map(turn, 3.0 * turn)
    assert not same_direction_map(turn, -turn)
    assert not same_direction_map(turn, euler_xyz_matrix((10.0, 20.0, 30.1)))
    assert same_direction_map(turn, euler_xyz_matrix((10.0, 20.0, 30.001)), tolerance=1e-4)


def test_refusals_carry_the_whole_message():
    with pytest.raises(ProbeError) as error:
        vector_transform_matrix("POINT", (0.0, 0.5, -2.0), ZERO, (1, 1, 1), name="Mapping.001")
    assert str(error.value) == (
        "Mapping.001: a non-zero Location (0, 0.5, -2) moves the lookup off the sphere's centre, which no set of "
        "distant lights can reproduce; set it to 0 or use the Vector type")
    with pytest.raises(ProbeError) as error:
        vector_transform_matrix("VECTOR", ZERO, ZERO, (1.5, 0, 2))
    assert str(error.value) == ("Mapping: a zero Scale (1.5, 0, 2) flattens the world onto a plane; every scale "
                                "component must be non-zero")
    with pytest.raises(ProbeError) as error:
        vector_transform_matrix("SKEW", ZERO, ZERO, (1, 1, 1), name="Node")
    assert str(error.value) == "Node: unknown vector type 'SKEW'"
    with pytest.raises(ProbeError) as error:
        axis_mapping_matrix("X", "W", "Z")
    assert str(error.value) == "Texture mapping: unknown axis 'W'"
    with pytest.raises(ProbeError) as error:
        axis_mapping_matrix("X", "X", "Z", name="Tex")
    assert str(error.value) == ("Tex: the axis mapping X/X/Z drops a dimension of the direction, so the world "
                                "cannot be seen as a sphere")


def test_axis_mapping_matrices_written_out():
    np.testing.assert_array_equal(axis_mapping_matrix("Z", "X", "Y"), [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(axis_mapping_matrix("Y", "X", "Z") @ [1, 2, 3], [2, 1, 3])
    with pytest.raises(ProbeError, match="drops a dimension"):
        axis_mapping_matrix("X", "Y", "NONE")  # NONE gives a zero row


def test_similarity_is_judged_relative_to_the_scale():
    """A uniform scale of 1e-6 is still a similarity; a 1e-6 relative shear of a unit matrix is not
    (the tolerance is 1e-9 of the squared scale, absolute)."""
    assert is_similarity(1e-6 * np.eye(3)) and is_similarity(3.0 * euler_xyz_matrix((10, 20, 30)))
    sheared = np.eye(3)
    sheared[0, 1] = 1e-6
    assert not is_similarity(sheared) and not is_similarity(1e3 * sheared)
    assert is_similarity(np.diag([1.0, 1.0, 1.0 + 1e-12]))
    assert not is_similarity(np.diag([1.0, 1.0, 1.0 + 2e-9]))  # squared: 4e-9 over, past 1e-9 (no relative slack)
    assert is_similarity(1e3 * np.diag([1.0, 1.0, 1.0 + 1e-10]))  # 2e-4 over of 1e6: within 1e-9 of it


def test_solid_angle_weights_are_float32_and_exact_for_a_stretch():
    """lookup = diag(1, 1, 2): the world direction of image direction d is normalize(M^-1 d), and the
    solid angle stretches by |det M^-1| / |M^-1 d|^3 = 0.5 / (sin^2 t + cos^2 t / 4)^(3/2) at polar angle t."""
    weights = solid_angle_weights(np.diag([1.0, 1.0, 2.0]), 8, 4)
    assert weights.dtype == np.float32
    theta = np.pi * (np.arange(4) + 0.5) / 4
    expected = 0.5 / (np.sin(theta) ** 2 + np.cos(theta) ** 2 / 4) ** 1.5
    np.testing.assert_allclose(weights, np.repeat(expected[:, None], 8, axis=1), rtol=1e-6)


def test_a_mirrored_matrix_records_the_rotation_of_its_negative():
    matrix = oracles.euler_xyz(30.0, -20.0, 50.0)
    np.testing.assert_allclose(rotation_euler_degrees(-2.0 * matrix), (30.0, -20.0, 50.0), atol=1e-9)
    np.testing.assert_allclose(rotation_euler_degrees(oracles.euler_xyz(0.0, 90.0, 0.0)), (0.0, 90.0, 0.0), atol=1e-6)
    np.testing.assert_allclose(rotation_euler_degrees(oracles.euler_xyz(0.0, -90.0, 0.0)), (0.0, -90.0, 0.0),
                               atol=1e-6)


def test_a_non_finite_component_is_named_in_the_whole_message():
    with pytest.raises(ProbeError) as error:
        vector_transform_matrix("VECTOR", ZERO, (0.0, float("nan"), 1.5), (1, 1, 1))
    assert str(error.value) == "Mapping: Rotation (0, nan, 1.5) is not a finite number in every component"


def test_a_scale_is_uniform_within_a_millionth_of_its_size_however_small():
    """Sizes that differ by 5e-6 of them are not uniform, 5e-7 are; the test is relative, so a
    scale of 1e-9 with one component three times the others is not uniform either."""
    assert following_turn("VECTOR", (1.0, 1.0 + 5e-6, 1.0)) is None
    assert following_turn("VECTOR", (1.0, 1.0 + 5e-7, -1.0)) is not None
    assert following_turn("TEXTURE", (1e-9, 3e-9, 1e-9)) is None
    assert following_turn("TEXTURE", (1e-9, -1e-9, 1e-9)) is not None


def test_a_float32_rig_matrix_is_inverted_in_double_precision():
    """fixed @ rig^-1 times rig gives back fixed to 1e-12; a float32 inverse would be off by ~1e-7."""
    rig = (2.0 * oracles.euler_xyz(10.0, 20.0, 30.0)).astype(np.float32)
    fixed = np.diag([1.0, 2.0, 0.5])
    np.testing.assert_allclose(rig_lookup_matrix(rig, fixed) @ rig.astype(np.float64), fixed, rtol=0, atol=1e-12)


def test_same_direction_map_compares_in_double_precision_to_an_absolute_tolerance():
    """Both matrices are scaled to determinant 1 in float64: a float32 matrix is the same map as its
    float64 copy even to 1e-12. The tolerance is absolute: two shears with determinant 1 whose
    off-diagonal entries 10 and 10.00015 differ by 1.5e-4 are not the same map to 1e-4."""
    matrix = (3.0 * oracles.euler_xyz(10.0, 20.0, 30.0)).astype(np.float32)
    assert same_direction_map(matrix, matrix.astype(np.float64), tolerance=1e-12)
    assert same_direction_map(matrix.astype(np.float64), matrix, tolerance=1e-12)
    shear = np.eye(3)
    shear[0, 1] = 10.0
    other = shear.copy()
    other[0, 1] = 10.00015
    assert not same_direction_map(shear, other)
    assert same_direction_map(shear, other, tolerance=2e-4)


def _rotation_by_hand(rotation):
    """XYZ Euler R = Rz Ry Rx, written out."""
    x, y, z = rotation
    rx = np.array([[1, 0, 0], [0, np.cos(x), -np.sin(x)], [0, np.sin(x), np.cos(x)]])
    ry = np.array([[np.cos(y), 0, np.sin(y)], [0, 1, 0], [-np.sin(y), 0, np.cos(y)]])
    rz = np.array([[np.cos(z), -np.sin(z), 0], [np.sin(z), np.cos(z), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _blender_mapping(vector_type, rotation, scale, vector):
    """Cycles' svm_mapping on one direction, Location 0 (NORMAL normalised), from its source."""
    r, s = _rotation_by_hand(rotation), np.diag(scale)
    if vector_type in ("POINT", "VECTOR"):
        return r @ s @ vector
    if vector_type == "TEXTURE":
        return np.linalg.inv(s) @ r.T @ vector
    out = r @ np.linalg.inv(s) @ vector
    return out / np.linalg.norm(out)


def _chain(stages, vector, zeroed=False):
    """The chain (the texture's side first) on ``vector``: the outermost stage first."""
    for vector_type, rotation, scale in reversed(stages):
        vector = _blender_mapping(vector_type, (0.0, 0.0, 0.0) if zeroed else rotation, scale, vector)
    return vector


def _lookup(stages):
    matrices = [vector_transform_matrix(vector_type, (0.0, 0.0, 0.0), rotation, scale)
                for vector_type, rotation, scale in stages]
    return rotation_part(functools.reduce(np.matmul, matrices))


ANGLE = st.floats(-np.pi, np.pi)
STAGE = st.tuples(st.sampled_from(VECTOR_TYPES), st.tuples(ANGLE, ANGLE, ANGLE),
                  st.sampled_from([(1.0, 1.0, 1.0), (2.0, 2.0, 2.0), (-0.5, -0.5, -0.5)]))


@settings(max_examples=200, deadline=None)
@given(stages=st.lists(STAGE, min_size=1, max_size=3), direction=st.tuples(ANGLE, ANGLE))
def test_a_uniformly_scaled_chain_is_its_zeroed_self_after_its_rotation(stages, direction):
    """Brute force: the chain equals its zeroed self applied to rotation_part(product of its matrices) d."""
    theta, phi = direction
    vector = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    assert rotation_comes_first([scale for _, _, scale in stages])
    lookup = _lookup(stages)
    np.testing.assert_allclose(lookup @ lookup.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(lookup) == pytest.approx(1.0)
    np.testing.assert_allclose(_chain(stages, vector), _chain(stages, lookup @ vector, zeroed=True), atol=1e-9)


def test_a_stretch_keeps_the_rotation_in_the_bake():
    stages = [("POINT", (0.4, 0.0, 0.7), (1.0, 2.0, 1.0))]
    assert not rotation_comes_first([scale for _, _, scale in stages])
    vector = np.array([0.0, 0.6, 0.8])
    assert not np.allclose(_chain(stages, vector), _chain(stages, _lookup(stages) @ vector, zeroed=True), atol=1e-3)
