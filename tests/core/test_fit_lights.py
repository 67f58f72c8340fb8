"""The fit method: lights fitted to the probe's irradiance, held to pixel-by-pixel sums.

Expected values come from the oracles (plain pixel sums), from probes built of known suns, and
from brute-force least squares over every active set."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.extract import extract_lights
from addon.core.fit_lights import MAX_FIT_LIGHTS, energies_under_total, least_squares_on_simplex
from addon.core.irradiance import ProbeIrradiance, fibonacci_normals, irradiance_error
from addon.core.probe import ProbeError

from .oracles import LUMA, euler_xyz, pixel_directions, pixel_energy, pixel_solid_angles


def brute_force_error(radiance, light_set, to_image=np.eye(3)):
    """rms of (lights' - probe's irradiance) / mean probe irradiance at the 1000 normals, the probe
    summed pixel by pixel and the lights as hard suns turned back into the image frame."""
    normals = fibonacci_normals(1000)
    directions = pixel_directions(*radiance.shape[:2]).reshape(-1, 3)
    probe = np.maximum(normals @ directions.T, 0.0) @ pixel_energy(radiance).ravel()
    suns = np.array([light.direction for light in light_set.lights]) @ np.asarray(to_image).T
    lights = np.maximum(normals @ suns.T, 0.0) @ np.array([light.strength for light in light_set.lights])
    return float(np.sqrt(np.mean(((lights / light_set.strength_scale - probe) / probe.mean()) ** 2)))


def pixel_rgb_total(radiance):
    return (radiance.astype(np.float64) * pixel_solid_angles(*radiance.shape[:2])[..., None]).sum(axis=(0, 1))


def sky(height=32, width=64, seed=3):
    """A smooth sky with a bright lobe and a dimmer coloured one: what few lights are for."""
    directions = pixel_directions(height, width)
    rng = np.random.default_rng(seed)
    lobes = [(np.array([0.3, 0.5, 0.8]), 40.0, (1.0, 0.9, 0.7)), (np.array([-0.7, 0.2, -0.1]), 6.0, (0.3, 0.5, 1.0))]
    radiance = np.full((height, width, 3), 0.05)
    for axis, sharpness, colour in lobes:
        axis = axis / np.linalg.norm(axis)
        radiance += np.exp(sharpness * (directions @ axis - 1.0))[..., None] * np.array(colour)
    return (radiance * (1.0 + 0.1 * rng.random((height, width, 1)))).astype(np.float32)


def test_the_fit_is_scored_as_a_pixel_by_pixel_sum_scores_it_and_beats_the_variance_cut():
    radiance = sky()  # 64 x 32: one irradiance cell per pixel, so the score itself is exact
    probe = ProbeIrradiance(radiance)
    # measured: 0.76, 0.32 and 0.39 of the variance cut's error at 2, 4 and 8 lights; bounds 1.2 times those
    for count, share in ((2, 0.9), (4, 0.38), (8, 0.47)):
        fitted = extract_lights(radiance, count, method="fit")
        variance = extract_lights(radiance, count, method="variance")
        assert irradiance_error(probe, fitted)["rms"] == pytest.approx(brute_force_error(radiance, fitted), rel=1e-9)
        assert brute_force_error(radiance, fitted) < share * brute_force_error(radiance, variance), count


def test_suns_of_a_probe_made_of_suns_are_found_with_their_colours():
    radiance = np.zeros((32, 64, 3), np.float32)
    suns = {(5, 10): (30.0, 20.0, 10.0), (20, 41): (2.0, 5.0, 9.0), (12, 60): (8.0, 8.0, 8.0)}
    for (row, column), rgb in suns.items():
        radiance[row, column] = rgb
    light_set = extract_lights(radiance, 3, method="fit")
    assert brute_force_error(radiance, light_set) < 1e-6
    directions = pixel_directions(32, 64)
    solid = pixel_solid_angles(32, 64)
    found = {tuple(np.round(light.direction, 6)): light for light in light_set.lights}
    for (row, column), rgb in suns.items():
        light = found[tuple(np.round(directions[row, column], 6))]
        np.testing.assert_allclose(light.rgb, np.array(rgb) * solid[row, column], rtol=1e-6)
        assert light.spread_angle == pytest.approx(0.0, abs=1e-3)


def test_a_rotated_fit_turns_its_lights_and_keeps_its_energies():
    radiance = sky(seed=5)
    rotation = (20.0, -35.0, 110.0)
    plain = extract_lights(radiance, 4, method="fit")
    turned = extract_lights(radiance, 4, method="fit", rotation_euler_deg=rotation)
    to_world = np.linalg.inv(euler_xyz(*rotation))
    for before, after in zip(plain.lights, turned.lights):
        np.testing.assert_allclose(after.direction, to_world @ np.array(before.direction), atol=1e-12)
        np.testing.assert_allclose(after.rgb, before.rgb, rtol=1e-12)
    assert brute_force_error(radiance, turned, euler_xyz(*rotation)) == pytest.approx(
        brute_force_error(radiance, plain), rel=1e-9)


@settings(max_examples=25)
@given(st.integers(3, 12), st.integers(0, 2 ** 32 - 1), st.integers(1, 8), st.floats(1.0, 8.0),
       st.floats(1e-3, 1e3), st.tuples(*[st.floats(-180, 180)] * 3))
def test_total_is_exact_and_colours_non_negative_on_random_probes(height, seed, count, contrast, strength, rotation):
    radiance = (np.random.default_rng(seed).random((height, 2 * height, 3)) ** contrast).astype(np.float32)
    count = min(count, height * 2 * height)
    light_set = extract_lights(radiance, count, method="fit", strength_scale=strength, rotation_euler_deg=rotation)
    assert len(light_set.lights) == count
    total = pixel_rgb_total(radiance) * strength
    np.testing.assert_allclose(light_set.total_rgb, total, rtol=1e-9)
    for light in light_set.lights:
        assert min(light.rgb) >= 0.0
        assert light.strength == pytest.approx(float(np.array(light.rgb) @ LUMA), rel=1e-12)
        assert np.linalg.norm(light.direction) == pytest.approx(1.0, abs=1e-12)
        assert 0.0 <= light.spread_angle <= 2.0 * np.pi
    # every coarse cell stands for exactly one light: the lights' solid angles tile the sphere
    assert sum(light.solid_angle for light in light_set.lights) == pytest.approx(pixel_solid_angles(
        height, 2 * height).sum(), rel=1e-12)


def test_every_light_records_the_pixels_it_stands_for():
    radiance = sky(64, 128)
    light_set = extract_lights(radiance, 6, method="fit")
    energy = pixel_energy(radiance)
    directions = pixel_directions(64, 128)
    for light in light_set.lights:
        x0, y0, x1, y1 = light.region
        assert 0 <= x0 < x1 <= 128 and 0 <= y0 < y1 <= 64
    # one cell per pixel here: the pixels nearest each light lie inside its region, and its spread
    # is the cone of their energy-weighted mean cosine to its direction
    nearest = np.argmax(directions.reshape(-1, 3) @ np.array([light.direction for light in light_set.lights]).T,
                        axis=1).reshape(64, 128)
    for index, light in enumerate(light_set.lights):
        rows, columns = np.nonzero(nearest == index)
        x0, y0, x1, y1 = light.region
        assert x0 <= columns.min() and columns.max() < x1 and y0 <= rows.min() and rows.max() < y1
        mine = nearest == index
        mean_cosine = (energy[mine] * (directions[mine] @ np.array(light.direction))).sum() / energy[mine].sum()
        assert light.spread_angle == pytest.approx(2.0 * np.arccos(2.0 * mean_cosine - 1.0), rel=1e-9)


def test_a_black_probe_gets_black_lights():
    radiance = np.zeros((8, 16, 3), np.float32)
    light_set = extract_lights(radiance, 3, method="fit")
    assert len(light_set.lights) == 3 and light_set.total_rgb == (0.0, 0.0, 0.0)
    assert irradiance_error(ProbeIrradiance(radiance), light_set) == {"rms": 0.0, "max": 0.0}


def test_the_fit_refuses_what_it_cannot_do():
    radiance = sky()
    with pytest.raises(ProbeError, match=f"at most {MAX_FIT_LIGHTS} lights, got {MAX_FIT_LIGHTS + 1}"):
        extract_lights(radiance, MAX_FIT_LIGHTS + 1, method="fit")
    with pytest.raises(ProbeError, match="cannot split at the horizon"):
        extract_lights(radiance, 4, method="fit", horizon_split=True)


def brute_force_nnls(matrix, target, total):
    """min |A x - b| over x >= 0 with sum x = total, by trying every set of free variables."""
    best, best_cost = np.zeros(matrix.shape[1]), np.inf
    for size in range(1, matrix.shape[1] + 1):
        for free in itertools.combinations(range(matrix.shape[1]), size):
            columns = matrix[:, free]
            kkt = np.block([[columns.T @ columns, np.ones((size, 1))], [np.ones((1, size)), np.zeros((1, 1))]])
            values = np.linalg.lstsq(kkt, np.append(columns.T @ target, total), rcond=None)[0][:size]  # Lagrange
            if np.all(values >= -1e-12):
                x = np.zeros(matrix.shape[1])
                x[list(free)] = values
                cost = np.sum((matrix @ x - target) ** 2)
                if cost < best_cost:
                    best, best_cost = x, cost
    return best, best_cost


@settings(max_examples=60)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 5), st.integers(6, 20), st.floats(0.01, 100.0))
def test_least_squares_on_the_simplex_finds_the_best_active_set(seed, size, rows, total):
    rng = np.random.default_rng(seed)
    matrix, target = rng.normal(size=(rows, size)), rng.normal(size=rows) * total
    x = least_squares_on_simplex(matrix.T @ matrix, matrix.T @ target, total)
    expected, cost = brute_force_nnls(matrix, target, total)
    assert np.all(x >= 0.0) and x.sum() == pytest.approx(total, rel=1e-9)
    assert np.sum((matrix @ x - target) ** 2) == pytest.approx(cost, rel=1e-7, abs=1e-12 * total ** 2)
    np.testing.assert_allclose(x, expected, atol=1e-6 * total)


@settings(max_examples=60)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 5), st.floats(0.1, 100.0))
def test_energies_under_a_total_are_the_best_non_negative_ones_with_that_sum(seed, size, total):
    rng = np.random.default_rng(seed)
    normals = fibonacci_normals(60)
    lobes = np.maximum(normals @ (fibonacci_normals(size) @ euler_xyz(10, 20, 30).T).T, 0.0)
    target = lobes @ rng.random(size) * total + 0.2 * total * rng.random(60)
    energies = energies_under_total(lobes, target, total)
    assert np.all(energies >= 0.0)
    assert energies.sum() == pytest.approx(total, rel=1e-12)
    _, cost = brute_force_nnls(lobes, target, total)
    assert np.sum((lobes @ energies - target) ** 2) == pytest.approx(cost, rel=1e-9, abs=1e-12 * total ** 2)
