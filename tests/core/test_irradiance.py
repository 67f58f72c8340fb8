import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.color import luminance
from addon.core.extract import METHODS, extract_lights
from addon.core.lights import Light, LightSet
from addon.core.irradiance import (
    CoarseCells, ProbeIrradiance, coarse_direction_sums, fibonacci_normals, irradiance_error)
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


def brute_force_cells(radiance, grid_width=128, grid_height=64):
    """sum Y * dw * w over each cell of the grid (128 x 64 unless told), pixel by pixel."""
    height, width = radiance.shape[:2]
    directions = direction_from_angles(row_polar_angles(height)[:, None], column_azimuths(width)[None, :])
    energy = luminance(radiance.astype(np.float64)) * row_solid_angles(height, width)[:, None]
    row_edges = np.linspace(0, height, grid_height + 1).round().astype(int)[:-1]
    column_edges = np.linspace(0, width, grid_width + 1).round().astype(int)[:-1]
    return np.add.reduceat(np.add.reduceat(energy[:, :, None] * directions, row_edges, axis=0),
                           column_edges, axis=1).reshape(-1, 3)


def test_coarse_cells_hold_the_exact_sums_of_their_pixels():
    radiance = np.random.default_rng(5).random((200, 400, 3)).astype(np.float32) ** 8
    np.testing.assert_allclose(coarse_direction_sums(radiance), brute_force_cells(radiance), rtol=1e-9, atol=1e-15)


def test_coarse_cells_on_a_grid_of_any_size_hold_the_exact_sums_of_their_pixels():
    radiance = np.random.default_rng(7).random((30, 50, 3)).astype(np.float32) ** 4
    got = coarse_direction_sums(radiance, 7, 5)  # 7 columns x 5 rows of cells
    assert got.shape == (35, 3)
    np.testing.assert_allclose(got, brute_force_cells(radiance, 7, 5), rtol=1e-9, atol=1e-15)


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
    # Four lights on a uniform sphere are four lunes' suns on the equator: a normal at a pole sees
    # none of them, err = -1 there (the Fibonacci normal nearest a pole leans 2.6 degrees off it:
    # measured 0.9455). 64 lights, measured: rms 0.0074, max 0.020 (median cut), 0.0103 and 0.034
    # (variance); the bounds are 1.3 times the larger.
    for method in METHODS:
        error = irradiance_error(probe, extract_lights(radiance, 64, method=method))
        assert error["rms"] < 0.0134 and error["max"] < 0.044
        coarse = irradiance_error(probe, extract_lights(radiance, 4, method=method))
        assert coarse["max"] == pytest.approx(0.9455, abs=2e-3) and coarse["rms"] > 20 * error["rms"]


def hand_made_lights(width, height, *suns):
    """A LightSet of (direction, strength) suns, built without any extraction."""
    lights = [Light(direction=tuple(map(float, direction)), rgb=(strength,) * 3, strength=float(strength),
                    color=(1.0, 1.0, 1.0), solid_angle=0.0, angle=0.0, region=(0, 0, 1, 1), centroid_px=(0.5, 0.5),
                    spread_angle=0.0)
              for direction, strength in suns]
    return LightSet(lights=lights, width=width, height=height, method="by hand", strength_scale=1.0,
                    rotation_euler_deg=(0.0, 0.0, 0.0))


def sky_probe(height=64):
    """Radiance 1 over the upper hemisphere, black ground."""
    radiance = np.zeros((height, 2 * height, 3), np.float32)
    radiance[:height // 2] = 1.0
    return radiance


def test_two_level_sky_with_one_sun_at_the_zenith():
    """A sky of radiance 1 over black ground gives a surface of normal n (n_z = c) the irradiance
    pi (1 + c) / 2, whose mean over the sphere is pi / 2. One sun of strength pi at the zenith gives
    pi max(0, c). err = (pi max(0, c) - pi (1 + c) / 2) / (pi / 2) = c - 1 for c >= 0, -1 - c below:
    |err| = 1 - |c|. The N = 1000 Fibonacci normals have c = 1 - (2k + 1) / N, so |c| runs over
    1/N, 3/N, ... (N-1)/N twice and rms = sqrt(mean of ((2m + 1) / N)^2) = sqrt((N^2 - 1) / 3 N^2)
    = 0.5773500, max = 1 - 1/N = 0.999. Measured at 64 x 128 pixels: rms off by 2.3e-7, max by 5.4e-6
    (the probe side's pixel sums); the tolerances are ten times that."""
    count = 1000
    error = irradiance_error(ProbeIrradiance(sky_probe()), hand_made_lights(128, 64, ((0, 0, 1), np.pi)))
    assert error["rms"] == pytest.approx(np.sqrt((count ** 2 - 1) / (3 * count ** 2)), abs=3e-6)
    assert error["max"] == pytest.approx(1 - 1 / count, abs=6e-5)


def test_two_level_sky_with_its_sun_misplaced_at_the_horizon():
    """The same sky, its sun of strength pi moved to the horizon (+X): err = 2 max(0, n_x) - 1 - n_z.
    Over the sphere E[max(0, x)^2] = 1/6, E[(1 + z)^2] = 4/3, E[max(0, x)] = 1/4, E[max(0, x) z] = 0,
    so rms^2 = 4/6 + 4/3 - 4/4 = 1. |err| peaks at 2 facing the zenith; the Fibonacci normal nearest
    it with n_x <= 0 (k = 1, c = 1 - 3/N) gives 1 + c = 1.997. Measured: rms 1.000058 (the normals'
    sampling), max 1.99733; tolerances 3e-4 and 1e-3."""
    error = irradiance_error(ProbeIrradiance(sky_probe()), hand_made_lights(128, 64, ((1, 0, 0), np.pi)))
    assert error["rms"] == pytest.approx(1.0, abs=3e-4)
    assert error["max"] == pytest.approx(1.997, abs=1e-3)


def test_one_bright_pixel_with_a_sun_half_too_strong():
    """One pixel of energy e = Y dw in direction d lights a normal n with e max(0, n . d), whose mean
    over the sphere is e / 4. A sun at d of strength 1.5 e: err = 0.5 e max(0, n . d) / (e / 4)
    = 2 max(0, n . d); with E[max(0, c)^2] = 1/6, rms = 2 / sqrt(6) = 0.816497 and max = 2 (n = d).
    Measured: rms off by 4.4e-6, max 1.99972 (no normal exactly at d); tolerances 5e-5 and 1e-3.
    The pixel's direction and energy are worked out here from its row and column."""
    height, width, row, column = 32, 64, 9, 40
    radiance = np.zeros((height, width, 3), np.float32)
    radiance[row, column] = (3.0, 2.0, 1.0)
    theta, phi = np.pi * (row + 0.5) / height, np.pi - 2 * np.pi * (column + 0.5) / width
    direction = (np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta))
    energy = (0.2126 * 3 + 0.7152 * 2 + 0.0722 * 1) * (2 * np.pi / width) * (np.pi / height) * np.sin(theta)
    probe = ProbeIrradiance(radiance)
    error = irradiance_error(probe, hand_made_lights(width, height, (direction, 1.5 * energy)))
    assert error["rms"] == pytest.approx(2 / np.sqrt(6), abs=5e-5)
    assert error["max"] == pytest.approx(2.0, abs=1e-3)
    exact = irradiance_error(probe, hand_made_lights(width, height, (direction, energy)))
    assert exact["rms"] < 1e-9 and exact["max"] < 1e-9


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


@pytest.mark.parametrize("strength", [1e305, 1.5e307, 1e-300, 3e-305])
def test_the_error_does_not_depend_on_the_strength_even_at_its_extremes(strength):
    """A ratio of irradiances, both scaled by the strength. Scaling the probe's side first, its sum
    over the 1000 normals overflowed (here at 1.5e307; at 1e305 for a brighter probe) and the error
    read 0; near the smallest doubles the lights' strengths lose digits that a ratio at strength 1
    keeps."""
    radiance = np.random.default_rng(2).random((16, 32, 3)).astype(np.float32) ** 3
    probe = ProbeIrradiance(radiance)
    plain = irradiance_error(probe, extract_lights(radiance, 16))
    assert plain["rms"] > 0.01
    scaled = irradiance_error(probe, extract_lights(radiance, 16, strength_scale=strength))
    assert scaled["rms"] == pytest.approx(plain["rms"], rel=1e-12)
    assert scaled["max"] == pytest.approx(plain["max"], rel=1e-12)


@pytest.mark.parametrize("name", SMALL_PROBES)
def test_error_shrinks_as_lights_are_added_and_stays_in_bounds(shared_probe, name):
    radiance = prepare_radiance(read_probe_pixels(shared_probe(name)))
    probe = ProbeIrradiance(radiance)
    for method in METHODS:
        errors = [irradiance_error(probe, extract_lights(radiance, count, method=method)) for count in (4, 16, 64, 256)]
        rms = [error["rms"] for error in errors]
        assert rms == sorted(rms, reverse=True), (method, rms)
        assert rms[-1] < 0.1 * rms[0]
        # Worst of the five probes and both methods, measured: rms 0.067 at N = 16, rms 0.0156 and
        # max 0.065 at N = 64 (uffizi and ennis, median cut); the bounds are 1.3 times those.
        assert errors[1]["rms"] < 0.087 and errors[2]["rms"] < 0.02 and errors[2]["max"] < 0.085, (method, errors)


def test_coarse_cells_are_exact_whatever_the_chunking(monkeypatch):
    """Bands of rows are summed in chunks of CHUNK_PIXELS; chunks of a few rows must add up the same."""
    from addon.core import irradiance

    radiance = np.random.default_rng(6).random((128, 16, 3)).astype(np.float32)
    whole = coarse_direction_sums(radiance)
    monkeypatch.setattr(irradiance, "CHUNK_PIXELS", 16)  # one row per chunk, two rows per band
    np.testing.assert_allclose(coarse_direction_sums(radiance), whole, rtol=1e-12, atol=1e-18)


def test_irradiance_from_cells_does_not_sweep_the_image_again(monkeypatch):
    # An 8 x 16 image on the 128 x 64 grid: one pixel a cell, so the cells' irradiance is the
    # full-resolution sum exactly.
    from addon.core import irradiance

    radiance = np.random.default_rng(8).random((8, 16, 3)).astype(np.float32)
    cells = CoarseCells(8, 16)
    cells.add(0, luminance(radiance.astype(np.float64)))

    def no_second_sweep(*args, **kwargs):
        raise AssertionError("the image was swept again although its cells were given")

    monkeypatch.setattr(irradiance, "coarse_direction_sums", no_second_sweep)
    probe = ProbeIrradiance(cells=cells)
    np.testing.assert_allclose(probe.irradiance, full_resolution_irradiance(radiance, probe.normals), rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_coarse_cells_are_the_same_bits_however_the_rows_are_cut_and_ordered(data):
    """The cells do not depend on how the rows come (pieces, their order, threads): the stored error
    is then the same bytes on every run and thread count. Summing pieces as they arrive does not do
    this: rounding depends on the order."""
    height, width = 40, 80
    luminance_rows = luminance(np.random.default_rng(3).random((height, width, 3)) ** 6)
    cuts = sorted(data.draw(st.sets(st.integers(1, height - 1), max_size=20), label="cuts"))
    pieces = list(zip([0, *cuts], [*cuts, height]))
    order = data.draw(st.permutations(pieces), label="order")
    whole = CoarseCells(height, width, grid_width=8, grid_height=4)
    whole.add(0, luminance_rows)
    pieced = CoarseCells(height, width, grid_width=8, grid_height=4)
    for start, stop in order:
        pieced.add(start, luminance_rows[start:stop])
    np.testing.assert_array_equal(pieced.vectors(), whole.vectors())


def test_coarse_cells_refuse_to_give_sums_with_rows_missing():
    cells = CoarseCells(10, 20, grid_width=4, grid_height=2)
    cells.add(0, np.ones((7, 20)))
    with pytest.raises(ValueError, match="3 rows of the image were never added"):
        cells.vectors()
