"""How a world shader turns a world direction into an image lookup direction.

Blender's Mapping node and an Environment Texture's own texture mapping transform the
vector before the lat-long lookup. Cycles normalises the looked-up direction, so only the
3 x 3 linear part matters and a translation cannot be represented: it is refused. The
matrices here follow Cycles (svm_mapping.h and TextureMapping::compute_transform):

    POINT    lookup = R S v (+ location)
    TEXTURE  lookup = (T R S)^-1 v, i.e. S^-1 R^T (v - location)
    VECTOR   lookup = R S v
    NORMAL   lookup = (R S)^-T v = R S^-1 v

with R the XYZ Euler rotation (radians) and S the diagonal scale. Nothing here imports bpy:
callers pass plain tuples read from the nodes.
"""

from dataclasses import dataclass

import numpy as np

from .probe import ProbeError
from .sphere import column_azimuths, direction_from_angles, euler_matrix, euler_xyz_matrix, row_polar_angles

VECTOR_TYPES = ("POINT", "TEXTURE", "VECTOR", "NORMAL")
AXES = ("NONE", "X", "Y", "Z")


def vector_transform_matrix(vector_type, location, rotation, scale, name="Mapping"):
    """The 3 x 3 matrix a Mapping node (or texture mapping) of ``vector_type`` applies to a
    direction; ``rotation`` is an XYZ Euler in radians. Raises ProbeError where the result
    is not a linear map of directions (a location on POINT/TEXTURE, a zero scale)."""
    if vector_type not in VECTOR_TYPES:
        raise ProbeError(f"{name}: unknown vector type {vector_type!r}")
    for label, values in (("Location", location), ("Rotation", rotation), ("Scale", scale)):
        if not np.all(np.isfinite(np.asarray(values, np.float64))):
            raise ProbeError(f"{name}: {label} ({', '.join(f'{float(c):g}' for c in values)}) is not a finite "
                             "number in every component")
    if vector_type in ("POINT", "TEXTURE") and any(float(c) != 0.0 for c in location):
        raise ProbeError(
            f"{name}: a non-zero Location ({', '.join(f'{float(c):g}' for c in location)}) moves the "
            "lookup off the sphere's centre, which no set of distant lights can reproduce; set it to 0 "
            "or use the Vector type")
    scale = np.asarray(scale, np.float64)
    if np.any(scale == 0.0):
        raise ProbeError(f"{name}: a zero Scale ({', '.join(f'{c:g}' for c in scale)}) flattens the world "
                         "onto a plane; every scale component must be non-zero")
    rotation_matrix = euler_xyz_matrix(np.degrees(np.asarray(rotation, np.float64)))
    if vector_type == "TEXTURE":
        return np.diag(1.0 / scale) @ rotation_matrix.T
    if vector_type == "NORMAL":
        return rotation_matrix @ np.diag(1.0 / scale)
    return rotation_matrix @ np.diag(scale)


def axis_mapping_matrix(mapping_x="X", mapping_y="Y", mapping_z="Z", name="Texture mapping"):
    """The axis remapping of texture mapping (its X/Y/Z 'Projection' menus): output component
    i takes input component ``mapping_i`` (NONE gives 0)."""
    matrix = np.zeros((3, 3))
    for row, axis in enumerate((mapping_x, mapping_y, mapping_z)):
        if axis not in AXES:
            raise ProbeError(f"{name}: unknown axis {axis!r}")
        if axis != "NONE":
            matrix[row, AXES.index(axis) - 1] = 1.0
    if abs(np.linalg.det(matrix)) < 0.5:
        raise ProbeError(f"{name}: the axis mapping {mapping_x}/{mapping_y}/{mapping_z} drops a dimension "
                         "of the direction, so the world cannot be seen as a sphere")
    return matrix


def is_similarity(matrix, tolerance=1e-9):
    """True for a rotation (or reflection) times a uniform scale: it moves no solid angle."""
    matrix = np.asarray(matrix, np.float64)
    gram = matrix @ matrix.T
    return bool(np.allclose(gram, np.eye(3) * gram[0, 0], rtol=0.0, atol=tolerance * gram[0, 0]))


def solid_angle_weights(lookup_matrix, width, height):
    """Per-pixel factor (H x W, float32) turning image solid angle into world solid angle.

    A world direction w is looked up at d = normalize(M w); the inverse map d -> w =
    normalize(M^-1 d) stretches solid angle by |det M^-1| / |M^-1 d|^3. Weighting radiance by
    it makes the median cut's energies those of the world the renderer sees. All ones for
    rotations and uniform scales.
    """
    inverse = np.linalg.inv(np.asarray(lookup_matrix, np.float64))
    directions = direction_from_angles(row_polar_angles(height)[:, None], column_azimuths(width)[None, :])
    world = directions @ inverse.T
    lengths = np.linalg.norm(world, axis=2)
    return (abs(np.linalg.det(inverse)) / lengths ** 3).astype(np.float32)


def world_radiance(radiance, lookup_matrix):
    """``radiance`` as the world sees it through ``lookup_matrix``: unchanged for similarities,
    weighted by solid_angle_weights for a non-uniform scale."""
    if is_similarity(lookup_matrix):
        return radiance
    height, width = radiance.shape[:2]
    return radiance * solid_angle_weights(lookup_matrix, width, height)[:, :, None]


def rotation_euler_degrees(matrix):
    """Blender XYZ Euler angles (degrees) of the rotation closest to ``matrix`` (its polar
    factor), for recording alongside the exact matrix."""
    u, _, vt = np.linalg.svd(np.asarray(matrix, np.float64))
    rotation = u @ vt
    if np.linalg.det(rotation) < 0.0:
        rotation = -rotation  # a mirror: record the rotation part of -M
    y = np.arcsin(np.clip(-rotation[2, 0], -1.0, 1.0))
    if abs(rotation[2, 0]) < 1.0 - 1e-12:
        x = np.arctan2(rotation[2, 1], rotation[2, 2])
        z = np.arctan2(rotation[1, 0], rotation[0, 0])
    else:  # gimbal lock: only x - z (or x + z) is defined; put it all in x
        x = np.arctan2(-rotation[1, 2], rotation[1, 1])
        z = 0.0
    return tuple(float(np.degrees(a)) for a in (x, y, z))


@dataclass(frozen=True)
class FollowingTurn:
    """How an object turns so that its matrix is a positive multiple of the inverse of one
    lookup stage (a Mapping node, or texture mapping with its axis mapping) at every rotation:

        matrix = before @ euler_matrix(sign * rotation, rotation_mode) @ diag(scale)

    ``before`` is constant (an axis mapping, a mirror) and becomes the object's parent inverse;
    ``scale`` (+1 or -1 per axis) its own scale; only the rotation is driven.
    """

    rotation_mode: str
    sign: float
    before: tuple  # 3 x 3, as nested tuples so that turns compare by value
    scale: tuple

    def matrix(self, rotation):
        return (np.asarray(self.before) @ euler_matrix(self.sign * np.asarray(rotation, np.float64),
                                                       self.rotation_mode) @ np.diag(self.scale))


def following_turn(vector_type, scale, axis_matrix=None):
    """The FollowingTurn of a lookup stage of ``vector_type`` with ``scale`` (after ``axis_matrix``,
    the texture mapping's axis permutation), or None when its scale is not the same size on every
    axis: such a stage changes solid angles, so no turning object can follow it.

    With R the XYZ Euler rotation (R = Rz Ry Rx) and S = s D the scale (D its signs):
    POINT, VECTOR (R S) and NORMAL (R S^-1) invert to a multiple of D R^-1, and
    R^-1 = Rx(-x) Ry(-y) Rz(-z) is the "ZYX" Euler of the negated angles; TEXTURE (S^-1 R^T)
    inverts to a multiple of R D, the "XYZ" Euler itself. The axis permutation A comes first in
    the lookup, so its inverse A^T comes last (leftmost) in the object's matrix.
    """
    scale = np.asarray(scale, np.float64)
    size = np.abs(scale)
    if not np.allclose(size, size[0], rtol=1e-6, atol=0.0):
        return None
    signs = np.sign(scale)
    axis_inverse = np.eye(3) if axis_matrix is None else np.asarray(axis_matrix, np.float64).T
    if vector_type == "TEXTURE":
        return FollowingTurn("XYZ", 1.0, _nested(axis_inverse), tuple(float(c) for c in signs))
    return FollowingTurn("ZYX", -1.0, _nested(axis_inverse @ np.diag(signs)), (1.0, 1.0, 1.0))


def _nested(matrix):
    return tuple(tuple(float(c) for c in row) for row in matrix)


def rig_local_direction(direction, lookup_matrix, fixed_matrix):
    """A light's direction in the frame of a rig's innermost object, whose matrix is (a multiple
    of) lookup^-1 @ fixed: the image direction the light was found at, seen back through
    ``fixed_matrix``, the product of the stages the rig cannot turn (identity when it turns all)."""
    image_direction = np.asarray(lookup_matrix, np.float64) @ np.asarray(direction, np.float64)
    local = np.linalg.solve(np.asarray(fixed_matrix, np.float64), image_direction)
    return local / np.linalg.norm(local)


def rig_lookup_matrix(rig_matrix, fixed_matrix):
    """The lookup matrix (up to a positive factor) that a rig whose innermost object has
    ``rig_matrix`` shows its lamps under: fixed @ rig^-1."""
    return np.asarray(fixed_matrix, np.float64) @ np.linalg.inv(np.asarray(rig_matrix, np.float64))


def same_direction_map(a, b, tolerance=1e-4):
    """Whether two invertible 3 x 3 matrices turn every direction the same way, i.e. one is a
    positive multiple of the other (each is scaled to determinant +-1 and compared)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    normalised = [m / np.cbrt(abs(np.linalg.det(m))) for m in (a, b)]
    return bool(np.allclose(normalised[0], normalised[1], rtol=0.0, atol=tolerance))


def rotation_comes_first(scales):
    """Whether a chain of lookup stages with these ``scales`` ((x, y, z) each) does the same as its rotations
    alone followed by the chain with every rotation zero, so that a world baked with the rotations zeroed is
    the real one seen through the rotations: true where every scale is the same number on all axes (a
    multiple of the identity commutes with any rotation; vector_transform_matrix refuses translations)."""
    return all(scale[0] != 0.0 and np.allclose(scale, scale[0], rtol=1e-6, atol=0.0) for scale in scales)


def rotation_part(matrix):
    """The rotation R of a matrix c R (c any non-zero number, R orthonormal with determinant +1)."""
    matrix = np.asarray(matrix, np.float64)
    return matrix / np.cbrt(np.linalg.det(matrix))
