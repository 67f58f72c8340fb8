"""The probe's nine spherical-harmonic coefficients (SH9), the real-time baseline our lights are
measured against (Ramamoorthi & Hanrahan, "An Efficient Representation for Irradiance Environment
Maps", SIGGRAPH 2001).

L_lm = sum over pixels of L * dw * Y_lm(w), per rgb channel, in the probe's image frame; the
irradiance they give is E(n) = sum A_l L_lm Y_lm(n) with A_0 = pi, A_1 = 2 pi / 3, A_2 = pi / 4
(the cosine lobe's own band weights), not clamped at 0, as an engine evaluates it.

The nine basis functions are polynomials of degree 2 in x = sin t cos p, y = sin t sin p,
z = cos t, and each is a row factor (of t) times a column factor (of p), so the coefficients
of every pixel are summed exactly in one float64 sweep: each band of rows is collapsed onto
its columns with six row factors, and the columns with five column factors.
"""

import numpy as np

from .color import REC709_LUMA
from .irradiance import relative_error
from .parallel import in_threads
from .sphere import column_azimuths, row_polar_angles, row_solid_angles

CHUNK_PIXELS = 1 << 15  # pixels converted to float64 at a time: they stay in cache
BAND_WEIGHTS = np.array([np.pi] + [2.0 * np.pi / 3.0] * 3 + [np.pi / 4.0] * 5)
_C0, _C1, _C2 = 0.5 / np.sqrt(np.pi), np.sqrt(3.0 / (4.0 * np.pi)), np.sqrt(15.0 / (4.0 * np.pi))
_C20, _C22 = np.sqrt(5.0 / (16.0 * np.pi)), np.sqrt(15.0 / (16.0 * np.pi))
# (row factor, column factor, constant) of each basis function, in the order L00, L1-1, L10, L11, L2-2,
# L2-1, L20, L21, L22; row factors 1, sin t, cos t, sin^2 t, sin t cos t, 3 cos^2 t - 1; column factors
# 1, sin p, cos p, sin 2p / 2, cos 2p
_TERMS = ((0, 0, _C0), (1, 1, _C1), (2, 0, _C1), (1, 2, _C1), (3, 3, _C2), (4, 1, _C2), (5, 0, _C20), (4, 2, _C2),
          (3, 4, _C22))


def sh9_basis(directions):
    """(..., 9) values of the nine real basis functions at unit ``directions`` (..., 3)."""
    x, y, z = np.moveaxis(np.asarray(directions, np.float64), -1, 0)
    return np.stack([np.full_like(x, _C0), _C1 * y, _C1 * z, _C1 * x, _C2 * x * y, _C2 * y * z,
                     _C20 * (3.0 * z * z - 1.0), _C2 * x * z, _C22 * (x * x - y * y)], axis=-1)


def sh9_coefficients(radiance):
    """(9, 3) coefficients of validated radiance (H x W x 3, row 0 at the top), image frame."""
    height, width = radiance.shape[:2]
    theta, phi = row_polar_angles(height), column_azimuths(width)
    sin_t, cos_t = np.sin(theta), np.cos(theta)
    row_factors = row_solid_angles(height, width) * np.stack(
        [np.ones(height), sin_t, cos_t, sin_t * sin_t, sin_t * cos_t, 3.0 * cos_t * cos_t - 1.0])
    column_factors = np.stack([np.ones(width), np.sin(phi), np.cos(phi), 0.5 * np.sin(2.0 * phi),
                               np.cos(2.0 * phi)], axis=1)
    rows_per_chunk = max(1, CHUNK_PIXELS // width)

    def chunk_sums(start):
        block = radiance[start:start + rows_per_chunk].astype(np.float64)
        columns = np.tensordot(row_factors[:, start:start + len(block)], block, axes=(1, 0))  # 6 x W x 3
        return np.einsum("rwc,wk->rkc", columns, column_factors)

    sums = np.sum(in_threads(chunk_sums, range(0, height, rows_per_chunk)), axis=0)  # 6 x 5 x 3
    return np.array([constant * sums[row, column] for row, column, constant in _TERMS])


def sh9_irradiance(coefficients, normals):
    """Irradiance at unit ``normals`` (M, 3): (M, 3) of (9, 3) rgb coefficients, (M,) of (9,) luminance ones."""
    coefficients = np.asarray(coefficients, np.float64)
    return sh9_basis(normals) @ (BAND_WEIGHTS.reshape((9,) + (1,) * (coefficients.ndim - 1)) * coefficients)


def sh9_luminance(coefficients):
    """(9,) luminance coefficients of (9, 3) rgb ones: luminance is linear."""
    return np.asarray(coefficients, np.float64) @ np.asarray(REC709_LUMA)


def sh9_irradiance_error(probe_irradiance, coefficients):
    """{"rms": .., "max": ..} of the SH9 irradiance of (9, 3) ``coefficients`` (image frame) against the
    probe's, exactly as irradiance.irradiance_error scores lights: same normals, same normalisation."""
    return relative_error(probe_irradiance, sh9_irradiance(sh9_luminance(coefficients), probe_irradiance.normals))
