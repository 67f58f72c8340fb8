"""The horizon split: a first cut at the world's horizon, then each method on the two sides."""

import warnings

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from addon.core.extract import extract_lights
from addon.core.horizon import horizon_is_a_row, share_counts
from addon.core.probe import ProbeError
from addon.core.sphere import row_solid_angles
from tests.core.invariants import coverage


def z_turn(degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def x_turn(degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.mark.parametrize("matrix, keeps", [
    (np.eye(3), True),
    (z_turn(73.0), True),
    (np.diag([2.0, 0.5, -1.0]), True),  # scales and a flipped up axis keep the horizontal plane
    (x_turn(0.5), False),
    (z_turn(30.0) @ x_turn(90.0), False),
    (np.array([[4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [4e-9, 0.0, 4.0]]), True),  # exactly 1e-9 of the largest entry
    (np.array([[4.0, 0.0, 0.0], [0.0, 4.0, 0.0], [0.0, 5e-9, 4.0]]), False),
    (1e3 * x_turn(np.degrees(5e-10)), True),  # a tilt of 5e-10 rad: 5e-7 against 1e-9 of 1000
    (1e-3 * x_turn(np.degrees(5e-6)), False),  # 5e-9 against 1e-9 of 0.001: relative, not absolute
])
def test_the_horizon_is_a_row_only_while_the_up_axis_is_kept(matrix, keeps):
    assert horizon_is_a_row(matrix) is keeps


@pytest.mark.parametrize("count, energies, capacities, expected", [
    (16, (3.0, 1.0), (512, 512), [12, 4]),
    (16, (1.0, 0.0), (512, 512), [15, 1]),  # a black ground still gets its one region
    (5, (1.0, 1.0), (512, 512), [3, 2]),  # equal remainders: the first side first
    (10, (9.0, 1.0), (4, 512), [4, 6]),  # a side cannot have more lights than pixels
    (2, (1e-9, 1.0), (8, 8), [1, 1]),
    (7, (1.0, 1.0, 2.0, 2.0), (9, 9, 9, 9), [1, 1, 3, 2]),  # ideal 7/6, 7/6, 7/3, 7/3: the first of equal remainders
    (5, (0.0, 0.0), (40, 40), [3, 2]),  # a black probe: an even share, 2.5 each
    (7, (0.0, 0.0, 0.0), (40, 40, 40), [3, 2, 2]),
])
def test_lights_are_shared_in_proportion_to_energy(count, energies, capacities, expected):
    assert share_counts(count, energies, np.array(capacities)) == expected


@given(st.integers(2, 60), st.floats(0.0, 1e3), st.floats(0.0, 1e3), st.integers(1, 40), st.integers(1, 40))
@example(5, 0.0, 0.0, 40, 40)  # black: 2.5 each
@example(7, 0.0, 0.0, 2, 40)  # black, the sky full at 2
@example(5, 9.0, 1.0, 2, 2)  # one light more than the pixels
def test_two_sides_get_the_feasible_count_nearest_their_energys_share(count, sky, ground, sky_pixels, ground_pixels):
    """Brute force over every split (a, count - a) with at least one light and at most one a pixel on
    each side: the sky's count is the feasible one nearest count x its share of the energy (an even
    share for a black probe), the larger on a tie (the first side takes an equal remainder); never
    with a NumPy warning (a black probe's energies are not divided by their total of 0)."""
    capacities = np.array([sky_pixels, ground_pixels])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if count > sky_pixels + ground_pixels:
            with pytest.raises(ProbeError, match=f"^{count} lights do not fit in {sky_pixels + ground_pixels} pixels$"):
                share_counts(count, (sky, ground), capacities)
            return
        shares = share_counts(count, (sky, ground), capacities)
    ideal = count * (sky / (sky + ground) if sky + ground > 0 else 0.5)
    feasible = [a for a in range(1, count) if a <= sky_pixels and count - a <= ground_pixels]
    best = min(feasible, key=lambda a: (abs(a - ideal), -a))
    assert shares == [best, count - best]


def test_the_minimum_of_one_light_is_taken_from_the_largest_excess():
    """Three sides, 3 lights, energies 0.01, 0.01 and 10: ideal 0.003, 0.003 and 2.994 lights; floors
    0, 0, 2 raised to one each make 4, and the one light too many comes off the only side with more
    than one (2 against 2.994), leaving one each. With 4 lights: ideal 0.004, 0.004, 3.992, floors
    raised to 1, 1, 3, which is 5: the third gives one back."""
    assert share_counts(3, (0.01, 0.01, 10.0), np.array([9, 9, 9])) == [1, 1, 1]
    assert share_counts(4, (0.01, 0.01, 10.0), np.array([9, 9, 9])) == [1, 1, 2]
    # ideal 0.1, 0.1, 2.0, 5.8 of 8: floors 0, 0, 2, 5 raised to 1, 1, 2, 5 make 9; the excesses are
    # 2 - 2.0 = 0 and 5 - 5.8 = -0.8, so the third side gives its light back, not the largest
    assert share_counts(8, (0.1, 0.1, 2.0, 5.8), np.array([9, 9, 9, 9])) == [1, 1, 1, 5]
    with pytest.raises(ProbeError, match="^a horizon split needs at least 3 lights, got 2$"):
        share_counts(2, (1.0, 1.0, 1.0), np.array([9, 9, 9]))


def straddles(region, height):
    return region[1] < height // 2 < region[3]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 8), st.data(), st.sampled_from(["median-cut", "variance"]))
def test_no_region_straddles_the_horizon(half_height, data, method):
    height, width = 2 * half_height, 4 * half_height
    radiance = data.draw(arrays(np.float32, (height, width, 3), elements=st.floats(0, 100, width=32)))
    radiance[0, 0] += 1.0  # some light
    count = data.draw(st.integers(2, height * width))
    light_set = extract_lights(radiance, count, method=method, horizon_split=True)
    regions = [light.region for light in light_set.lights]
    assert len(regions) == count and light_set.horizon_split
    assert (coverage(regions, height, width) == 1).all()
    assert not any(straddles(region, height) for region in regions)


def test_median_cut_sides_get_lights_in_proportion_to_their_energy():
    height, width = 32, 64
    radiance = np.zeros((height, width, 3), np.float32)
    radiance[:16] = 3.0  # the sky: three times the radiance of the ground
    radiance[16:] = 1.0
    light_set = extract_lights(radiance, 16, horizon_split=True)
    sky = [light for light in light_set.lights if light.region[3] <= 16]
    assert len(sky) == 12  # both halves cover the same solid angle, so energies are 3 : 1
    for light in light_set.lights:  # every light stays on its own side of the horizon
        assert (light.direction[2] > 0) == (light in sky)


def test_a_black_ground_keeps_every_light_but_one_in_the_sky():
    radiance = np.zeros((16, 32, 3), np.float32)
    radiance[:8, ::3] = 5.0
    light_set = extract_lights(radiance, 8, horizon_split=True)
    lit = [light for light in light_set.lights if light.strength > 0]
    assert len(lit) == 7 and all(light.direction[2] > 0 for light in lit)
    solid_angles = row_solid_angles(16, 32)
    assert sum(light.solid_angle for light in light_set.lights if light.region[1] >= 8) == pytest.approx(
        solid_angles[8:].sum() * 32, rel=1e-12)  # the one ground region is the whole lower half


def test_without_the_split_a_region_can_straddle_the_horizon():
    radiance = np.ones((16, 32, 3), np.float32)
    # the sphere is wider than high, so the first median cut runs between columns: both halves straddle
    assert all(straddles(light.region, 16) for light in extract_lights(radiance, 2).lights)
    split = extract_lights(radiance, 2, horizon_split=True).lights
    assert sorted(light.region for light in split) == [(0, 0, 32, 8), (0, 8, 32, 16)]


def test_an_image_one_row_high_has_no_horizon_to_split_at():
    with pytest.raises(ProbeError) as error:
        extract_lights(np.ones((1, 8, 3), np.float32), 2, horizon_split=True)
    assert str(error.value) == "a 8x1 image has no rows on both sides of the horizon"


def test_a_tilted_lookup_or_a_single_light_is_refused():
    radiance = np.ones((16, 32, 3), np.float32)
    with pytest.raises(ProbeError, match="tilts"):
        extract_lights(radiance, 8, lookup_matrix=x_turn(20.0), horizon_split=True)
    for method in ("median-cut", "variance"):
        with pytest.raises(ProbeError, match="at least 2 lights"):
            extract_lights(radiance, 1, method=method, horizon_split=True)
    assert len(extract_lights(radiance, 8, lookup_matrix=z_turn(20.0), horizon_split=True).lights) == 8


def test_the_variance_cut_lets_the_two_sides_compete_by_variance():
    """A 4 x 8 probe: a dim sky with two lit pixels far apart, a ground with one bright pixel.
    4 lights by variance: the sky has all the variance (the ground's one pixel has none), so it is
    cut first, between its two pixels; then every region has none, and the brightest (the
    ground) is cut: 2 in the sky, 2 on the ground. The median cut shares by energy instead: the
    ground has 1000 times the sky's, so ideal 0.004 : 3.996, which is 1 : 3."""
    radiance = np.zeros((4, 8, 3), np.float32)
    radiance[0, 1] = radiance[1, 6] = 1.0
    radiance[3, 2] = 1000.0
    for method, in_the_sky in (("variance", 2), ("median-cut", 1)):
        regions = [light.region for light in extract_lights(radiance, 4, method=method, horizon_split=True).lights]
        assert sum(region[3] <= 2 for region in regions) == in_the_sky, method
        assert (coverage(regions, 4, 8) == 1).all() and not any(straddles(region, 4) for region in regions)


def test_a_side_gets_no_more_lights_than_its_pixels():
    """2 x 4 probe, black sky: 8 lights are one per pixel, 4 on each side, however bright the ground."""
    radiance = np.zeros((2, 4, 3), np.float32)
    radiance[1] = 10.0
    for method in ("median-cut", "variance"):
        regions = sorted(light.region for light in extract_lights(radiance, 8, method=method, horizon_split=True).lights)
        assert regions == sorted((x, y, x + 1, y + 1) for y in range(2) for x in range(4)), method


def test_single_pixel_halves_of_a_one_column_probe():
    radiance = np.ones((2, 1, 3), np.float32)
    for method in ("median-cut", "variance"):
        regions = [light.region for light in extract_lights(radiance, 2, method=method, horizon_split=True).lights]
        assert sorted(regions) == [(0, 0, 1, 1), (0, 1, 1, 2)], method
