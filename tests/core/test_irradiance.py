import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.color import luminance
from addon.core.extract import METHODS, extract_lights
from addon.core.irradiance import (
    CoarseCells, ProbeIrradiance, cached_probe_irradiance, coarse_direction_sums, fibonacci_normals, irradiance_error)
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from addon.core.sphere import (
    column_azimuths, direction_from_angles, euler_xyz_matrix, row_polar_angles, row_solid_angles)

SMALL_PROBES = ["probulator/grace.hdr", "probulator/pisa.hdr", "probulator/ennis.hdr", "probulator/uffizi.hdr",
                "probulator/wells.hdr"]


def full_resolution_irradiance(radiance, normals):
    """sum Y * dw * max(0, n . w) over every pixel."""
    height, width = radiance.shape[:2]
    directions = direction_from_angles(row_polar_angles(height)[:, None], column_azimuths(width)[None, :])
    energy = luminance(radiance.astype(np.float64)) * row_solid_angles(height, width)[:, None]
    return np.maximum(normals @ directions.reshape(-1, 3).T, 0.0) @ energy.ravel()


def test_fibonacci_normals_are_unit_even_and_deterministic():
    normals = fibonacci_normals(1000)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert np.linalg.norm(normals.mean(axis=0)) < 1e-3
    assert (np.abs(normals[:, 2]) < 0.5).mean() == pytest.approx(0.5, abs=0.01)  # equal area bands
    np.testing.assert_array_equal(normals, fibonacci_normals(1000))


def brute_force_cells(radiance):
    """sum Y * dw * w over each cell of the 128 x 64 grid, pixel by pixel."""
    height, width = radiance.shape[:2]
    directions = direction_from_angles(row_polar_angles(height)[:, None], column_azimuths(width)[None, :])
    energy = luminance(radiance.astype(np.float64)) * row_solid_angles(height, width)[:, None]
    row_edges = np.linspace(0, height, 65).round().astype(int)[:-1]
    column_edges = np.linspace(0, width, 129).round().astype(int)[:-1]
    return np.add.reduceat(np.add.reduceat(energy[:, :, None] * directions, row_edges, axis=0),
                           column_edges, axis=1).reshape(-1, 3)


def test_coarse_cells_hold_the_exact_sums_of_their_pixels():
    radiance = np.random.default_rng(5).random((200, 400, 3)).astype(np.float32) ** 8
    np.testing.assert_allclose(coarse_direction_sums(radiance), brute_force_cells(radiance), rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("method", METHODS)
def test_cells_filled_while_the_lights_are_summed_hold_the_same_sums(method):
    radiance = np.random.default_rng(6).random((130, 260, 3)).astype(np.float32) ** 8
    cells = CoarseCells(130, 260)
    light_set = extract_lights(radiance, 37, method=method, irradiance_cells=cells)
    np.testing.assert_allclose(cells.vectors(), brute_force_cells(radiance), rtol=1e-9, atol=1e-15)
    assert irradiance_error(ProbeIrradiance(cells=cells), light_set) == pytest.approx(
        irradiance_error(ProbeIrradiance(radiance), light_set), rel=1e-9)


def test_uniform_probe_has_irradiance_pi_and_many_lights_reproduce_it():
    radiance = np.ones((64, 128, 3), np.float32)
    probe = ProbeIrradiance(radiance)
    np.testing.assert_allclose(probe.irradiance, np.pi, rtol=1e-3)
    for method in METHODS:
        error = irradiance_error(probe, extract_lights(radiance, 64, method=method))
        assert error["rms"] < 0.02 and error["max"] < 0.05
        coarse = irradiance_error(probe, extract_lights(radiance, 4, method=method))
        assert coarse["rms"] > 5 * error["rms"]


def test_coarse_probe_side_matches_the_full_resolution_sum(shared_probe):
    radiance = prepare_radiance(read_probe_pixels(shared_probe("probulator/grace.hdr")))
    probe = ProbeIrradiance(radiance, normal_count=200)
    exact = full_resolution_irradiance(radiance, probe.normals)
    assert np.abs(probe.irradiance - exact).max() < 2e-3 * exact.mean()


def test_a_light_on_a_single_bright_pixel_has_no_error():
    radiance = np.zeros((32, 64, 3), np.float32)
    radiance[9, 40] = (3.0, 2.0, 1.0)
    error = irradiance_error(ProbeIrradiance(radiance), extract_lights(radiance, 1, method="variance"))
    assert error["rms"] < 1e-9 and error["max"] < 1e-9


@settings(max_examples=15, deadline=None)
@given(st.tuples(*[st.floats(-180, 180)] * 3), st.sampled_from(sorted(METHODS)))
def test_rotated_extraction_scores_the_same_as_unrotated(rotation, method):
    radiance = np.random.default_rng(11).random((16, 32, 3)).astype(np.float32) ** 4
    probe = ProbeIrradiance(radiance, normal_count=300)
    plain = irradiance_error(probe, extract_lights(radiance, 8, method=method))
    rotated_set = extract_lights(radiance, 8, method=method, rotation_euler_deg=rotation)
    rotated = irradiance_error(probe, rotated_set)
    assert rotated["rms"] == pytest.approx(plain["rms"], rel=1e-9, abs=1e-12)
    assert rotated["max"] == pytest.approx(plain["max"], rel=1e-9, abs=1e-12)
    matrix = euler_xyz_matrix(rotation)
    explicit_set = extract_lights(radiance, 8, method=method, lookup_matrix=matrix)
    assert irradiance_error(probe, explicit_set, lookup_matrix=matrix)["rms"] == pytest.approx(plain["rms"], rel=1e-9)


def test_scoring_in_the_wrong_frame_is_caught():
    radiance = np.zeros((16, 32, 3), np.float32)
    radiance[2:4, 5:7] = 10.0
    rotation = (0.0, 0.0, 90.0)
    light_set = extract_lights(radiance, 8, rotation_euler_deg=rotation)
    probe = ProbeIrradiance(radiance)
    assert irradiance_error(probe, light_set)["rms"] < 0.01
    assert irradiance_error(probe, light_set, lookup_matrix=np.eye(3))["rms"] > 0.3


def test_black_probe_scores_zero():
    radiance = np.zeros((8, 16, 3), np.float32)
    assert irradiance_error(ProbeIrradiance(radiance), extract_lights(radiance, 3)) == {"rms": 0.0, "max": 0.0}


def test_strength_scale_applies_to_both_sides():
    radiance = np.random.default_rng(2).random((16, 32, 3)).astype(np.float32)
    probe = ProbeIrradiance(radiance)
    plain = irradiance_error(probe, extract_lights(radiance, 16))
    scaled = irradiance_error(probe, extract_lights(radiance, 16, strength_scale=3.5))
    assert scaled["rms"] == pytest.approx(plain["rms"], rel=1e-9)


def test_cache_reuses_a_probe_by_its_pixels():
    radiance = np.random.default_rng(4).random((8, 16, 3)).astype(np.float32)
    first = cached_probe_irradiance(radiance)
    assert cached_probe_irradiance(radiance.copy()) is first
    assert cached_probe_irradiance(radiance * 2) is not first
    assert cached_probe_irradiance(radiance, key="file-sha") is not first


@pytest.mark.parametrize("name", SMALL_PROBES)
def test_error_shrinks_as_lights_are_added_and_stays_in_bounds(shared_probe, name):
    radiance = prepare_radiance(read_probe_pixels(shared_probe(name)))
    probe = ProbeIrradiance(radiance)
    for method in METHODS:
        errors = [irradiance_error(probe, extract_lights(radiance, count, method=method)) for count in (4, 16, 64, 256)]
        rms = [error["rms"] for error in errors]
        assert rms == sorted(rms, reverse=True), (method, rms)
        assert rms[-1] < 0.1 * rms[0]
        assert errors[1]["rms"] < 0.1 and errors[2]["rms"] < 0.03 and errors[2]["max"] < 0.1, (method, errors)
