"""SH9, held to pixel-by-pixel integration with the basis as printed in Ramamoorthi & Hanrahan
2001 (eq. 3: 0.282095, 0.488603, 1.092548, 0.315392, 0.546274) and to closed forms."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.irradiance import ProbeIrradiance, fibonacci_normals
from addon.core.spherical_harmonics import sh9_coefficients, sh9_irradiance, sh9_irradiance_error

from .oracles import LUMA, pixel_directions, pixel_energy, pixel_solid_angles


def printed_basis(directions):
    """The paper's nine basis functions, order L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22."""
    x, y, z = np.moveaxis(directions, -1, 0)
    return np.stack([0.282095 * np.ones_like(x), 0.488603 * y, 0.488603 * z, 0.488603 * x, 1.092548 * x * y,
                     1.092548 * y * z, 0.315392 * (3 * z * z - 1), 1.092548 * x * z, 0.546274 * (x * x - y * y)],
                    axis=-1)


def integrated(radiance):
    """(9, 3): sum over pixels of L dw Y_lm(w)."""
    height, width = radiance.shape[:2]
    weights = printed_basis(pixel_directions(height, width)) * pixel_solid_angles(height, width)[..., None]
    return np.einsum("hwk,hwc->kc", weights, radiance.astype(np.float64))


@settings(max_examples=30)
@given(st.integers(2, 24), st.integers(0, 2 ** 32 - 1), st.floats(1.0, 8.0))
def test_coefficients_are_the_pixel_by_pixel_integral(height, seed, contrast):
    radiance = (np.random.default_rng(seed).random((height, 2 * height, 3)) ** contrast).astype(np.float32)
    expected = integrated(radiance)
    np.testing.assert_allclose(sh9_coefficients(radiance), expected, rtol=2e-6,
                               atol=2e-6 * np.abs(expected).max())  # the printed constants have 6 digits


def test_a_constant_probe_has_only_l00_and_irradiance_pi():
    radiance = np.full((64, 128, 3), 2.0, np.float32)
    coefficients = sh9_coefficients(radiance)
    solid = pixel_solid_angles(64, 128).sum()  # 4 pi to the midpoint rule's 1e-4
    np.testing.assert_allclose(coefficients[0], 2.0 * solid / (2.0 * np.sqrt(np.pi)), rtol=1e-12)
    assert np.abs(coefficients[1:]).max() < 1e-3 * coefficients[0, 0]
    np.testing.assert_allclose(sh9_irradiance(coefficients, fibonacci_normals(50)), 2.0 * np.pi, rtol=1e-3)


def test_a_single_bright_pixel_gives_its_basis_values_and_the_clamped_cosine_s_sh_lobe():
    radiance = np.zeros((32, 64, 3), np.float32)
    radiance[7, 19] = (5.0, 3.0, 1.0)
    direction = pixel_directions(32, 64)[7, 19]
    energy = np.array([5.0, 3.0, 1.0]) * pixel_solid_angles(32, 64)[7, 19]
    coefficients = sh9_coefficients(radiance)
    np.testing.assert_allclose(coefficients, np.outer(printed_basis(direction), energy), rtol=2e-6, atol=1e-12)
    # the nine-term irradiance of a point light is the clamped cosine's SH projection, in closed form:
    # E(n) = rgb (1/4 + cos / 2 + 5/32 (3 cos^2 - 1)): A_l (2l + 1) / (4 pi) P_l(cos), the addition theorem
    normals = fibonacci_normals(200)
    cosine = normals @ direction
    expected = np.outer(0.25 + 0.5 * cosine + 5.0 / 32.0 * (3.0 * cosine ** 2 - 1.0), energy)
    np.testing.assert_allclose(sh9_irradiance(coefficients, normals), expected, rtol=1e-12, atol=1e-15)


def test_the_sh9_error_is_scored_exactly_as_the_lights_are():
    radiance = (np.random.default_rng(8).random((32, 64, 3)) ** 3).astype(np.float32)  # one cell per pixel
    radiance[5:7, 20:23] = 40.0  # a small bright source: an error of 4 %, far above the printed constants' 1e-6
    normals = fibonacci_normals(1000)
    directions = pixel_directions(32, 64).reshape(-1, 3)
    probe = np.maximum(normals @ directions.T, 0.0) @ pixel_energy(radiance).ravel()
    band = np.array([np.pi] + [2 * np.pi / 3] * 3 + [np.pi / 4] * 5)
    sh = printed_basis(normals) @ (band * (integrated(radiance) @ LUMA))
    error = (sh - probe) / probe.mean()
    got = sh9_irradiance_error(ProbeIrradiance(radiance), sh9_coefficients(radiance))
    assert np.sqrt(np.mean(error ** 2)) > 0.03
    # the printed constants' 1e-6 of the irradiance is 1e-5 of a difference 10 times smaller
    assert got["rms"] == pytest.approx(np.sqrt(np.mean(error ** 2)), rel=1e-4)
    assert got["max"] == pytest.approx(np.abs(error).max(), rel=1e-4)


@settings(max_examples=20)
@given(st.integers(0, 63), st.integers(0, 2 ** 32 - 1))
def test_turning_the_probe_about_the_pole_turns_each_band_s_pairs(shift, seed):
    """Rolling the columns by k turns the sky by a = -2 pi k / W about Z: (L11, L1-1) and (L21, L2-1)
    turn by a, (L22, L2-2) by 2a, the m = 0 terms stay."""
    radiance = (np.random.default_rng(seed).random((16, 64, 3)) ** 4).astype(np.float32)
    before, after = sh9_coefficients(radiance), sh9_coefficients(np.roll(radiance, shift, axis=1))
    angle = -2.0 * np.pi * shift / 64
    scale = np.abs(before).max()

    def turned(cosine_index, sine_index, times):
        c, s = np.cos(times * angle), np.sin(times * angle)
        return c * before[cosine_index] - s * before[sine_index], s * before[cosine_index] + c * before[sine_index]

    for index in (0, 2, 6):
        np.testing.assert_allclose(after[index], before[index], atol=1e-9 * scale)
    for cosine_index, sine_index, times in ((3, 1, 1), (7, 5, 1), (8, 4, 2)):
        expected_cosine, expected_sine = turned(cosine_index, sine_index, times)
        np.testing.assert_allclose(after[cosine_index], expected_cosine, atol=1e-9 * scale)
        np.testing.assert_allclose(after[sine_index], expected_sine, atol=1e-9 * scale)
