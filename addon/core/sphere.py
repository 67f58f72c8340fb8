"""Lat-long geometry: where each pixel looks and how much of the sphere it covers.

Conventions match Blender's Environment Texture (equirectangular), measured in Cycles:
row 0 is the top of the stored image, the image centre looks along +X, Z is up, and
pixel (i, j) looks at azimuth phi = pi - 2*pi*(j + 1/2)/W and polar angle
theta = pi*(i + 1/2)/H (elevation pi/2 - theta).
"""

import numpy as np


def row_polar_angles(height):
    """Polar angle theta (from +Z) of every pixel row's centre, top row first."""
    return np.pi * (np.arange(height, dtype=np.float64) + 0.5) / height


def column_azimuths(width):
    """Azimuth phi of every pixel column's centre, left column first."""
    return np.pi - 2.0 * np.pi * (np.arange(width, dtype=np.float64) + 0.5) / width


def row_solid_angles(height, width):
    """Solid angle of one pixel in each row: (2*pi/W) * (pi/H) * sin(theta)."""
    return (2.0 * np.pi / width) * (np.pi / height) * np.sin(row_polar_angles(height))


def direction_from_angles(theta, phi):
    """Unit vectors (..., 3) for polar angle theta and azimuth phi."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, np.float64), np.asarray(phi, np.float64))
    sin_theta = np.sin(theta)
    return np.stack([sin_theta * np.cos(phi), sin_theta * np.sin(phi), np.cos(theta)], axis=-1)


def pixel_direction(x, y, width, height):
    """Direction of continuous pixel coordinates (x right, y down from the top, centres at +1/2)."""
    theta = np.pi * np.asarray(y, np.float64) / height
    phi = np.pi - 2.0 * np.pi * np.asarray(x, np.float64) / width
    return direction_from_angles(theta, phi)


def direction_to_pixel(direction, width, height):
    """Continuous pixel coordinates (x, y) where a unit direction hits the image (inverse of pixel_direction)."""
    d = np.asarray(direction, np.float64)
    u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2.0 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[..., 2], -1.0, 1.0)) / np.pi
    return u * width, (1.0 - v) * height


def euler_xyz_matrix(degrees):
    """Rotation matrix of a Blender XYZ Euler rotation given in degrees (R = Rz @ Ry @ Rx)."""
    return euler_matrix(np.radians(np.asarray(degrees, np.float64)), "XYZ")


def euler_matrix(radians, order="XYZ"):
    """Rotation matrix of a Blender Euler rotation (radians, one angle per axis X, Y, Z) in any of
    Blender's rotation modes: ``order`` names the axes in the order they turn a vector, so "XYZ"
    is Rz @ Ry @ Rx and "ZYX" is Rx @ Ry @ Rz."""
    angles = dict(zip("XYZ", np.asarray(radians, np.float64)))
    matrix = np.eye(3)
    for axis in order:
        matrix = _axis_rotation(axis, angles[axis]) @ matrix
    return matrix


def _axis_rotation(axis, angle):
    c, s = np.cos(angle), np.sin(angle)
    if axis == "X":
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    if axis == "Y":
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def aim_quaternion(direction):
    """(w, x, y, z) of the shortest turn taking +Z to ``direction``, (1 + z, Z x d) normalised, in
    double precision: a lamp aimed with it points along ``direction`` to about 1e-7, where Blender's
    single-precision to_track_quat is off by up to 2.5e-6. Near -Z, 1 + z is taken as
    r (r / (1 - z)) with r = hypot(x, y), which keeps its digits; a half turn about X takes +Z to -Z
    itself. The quaternion is scaled to its largest component before it is normalised, so that
    components far below 1 (a direction within 1e-154 of -Z) do not underflow in its norm."""
    x, y, z = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    ring = np.hypot(x, y)
    quaternion = np.array([1.0 + z if z >= 0.0 else ring * (ring / (1.0 - z)), -y, x, 0.0])
    largest = np.abs(quaternion).max()
    if largest == 0.0:
        return (0.0, 1.0, 0.0, 0.0)
    quaternion /= largest
    return tuple(float(c) for c in quaternion / np.linalg.norm(quaternion))


def cone_angle(solid_angle):
    """Full apex angle (angular diameter) of a cone subtending ``solid_angle``: 2*acos(1 - omega/2pi)."""
    return 2.0 * np.arccos(np.clip(1.0 - np.asarray(solid_angle, np.float64) / (2.0 * np.pi), -1.0, 1.0))


def mean_cosine_cone_angle(mean_cosine):
    """Full apex angle of the uniform cone whose directions have mean cosine ``mean_cosine`` to its
    axis: (1 + cos a) / 2 = mean cosine, so the diameter is 2*acos(2 * mean_cosine - 1)."""
    return 2.0 * np.arccos(np.clip(2.0 * np.asarray(mean_cosine, np.float64) - 1.0, -1.0, 1.0))


def cone_mean_cosine(angle):
    """Mean cosine to its axis of the directions in a uniform cone of full apex angle ``angle``:
    (1 + cos(angle / 2)) / 2; the inverse of mean_cosine_cone_angle."""
    return 0.5 * (1.0 + np.cos(0.5 * np.asarray(angle, np.float64)))
