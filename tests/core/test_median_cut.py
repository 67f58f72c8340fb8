import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from addon.core.energy import EnergyMap
from addon.core.extract import extract_lights
from addon.core.median_cut import median_cut_regions
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from addon.core.sphere import direction_to_pixel, pixel_direction, row_solid_angles

from tests.core.invariants import block_average, coverage, exact_total, generic_probes


def assert_direction_inside_region(light, width, height):
    """Within the region's longitudes (when narrower than a half turn) and within its rows or poleward."""
    x0, y0, x1, y1 = light.region
    x, y = direction_to_pixel(np.array(light.direction), width, height)
    if (x1 - x0) < width / 2:
        assert (x - x0) % width <= (x1 - x0) + 1e-6
    middle = (y0 + y1) / 2
    if y < y0 - 1e-6:
        assert y0 <= middle and y < middle  # drifted up toward the north pole
    if y > y1 + 1e-6:
        assert y1 >= middle  # drifted down toward the south pole


@st.composite
def probes(draw):
    height = draw(st.integers(1, 12))
    width = draw(st.sampled_from([2 * height, 2 * height, height + 1]))
    values = st.floats(0, 1e4, allow_nan=False, width=32)
    radiance = draw(arrays(np.float32, (height, width, 3), elements=values))
    if draw(st.booleans()):
        radiance *= (np.arange(width) % 5 == 0)[None, :, None]  # black columns, ties in every cut
    count = draw(st.integers(1, height * width))
    return radiance, count


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(probes())
def test_lights_conserve_energy_and_regions_tile_the_image(case):
    radiance, count = case
    height, width = radiance.shape[:2]
    light_set = extract_lights(radiance, count)
    assert len(light_set.lights) == count
    assert (coverage([l.region for l in light_set.lights], height, width) == 1).all()
    total = exact_total(radiance)
    assert np.allclose(light_set.total_rgb, total, rtol=1e-9, atol=1e-300)
    for light in light_set.lights:
        assert np.isclose(np.linalg.norm(light.direction), 1.0)
        if light.strength > 0 and width == 2 * height:
            assert_direction_inside_region(light, width, height)


@pytest.mark.parametrize("count", [1, 2, 3, 7, 64, 100, 256])
@pytest.mark.parametrize("name", ["probulator/grace.hdr", "probulator/pisa.hdr", "pbrt_v2/grace_latlong.exr",
                                  "polyhaven_1k/noon_grass_1k.hdr"])
def test_real_probes(shared_probe, name, count):
    radiance = prepare_radiance(read_probe_pixels(shared_probe(name)))
    height, width = radiance.shape[:2]
    light_set = extract_lights(radiance, count)
    assert len(light_set.lights) == count
    assert (coverage([l.region for l in light_set.lights], height, width) == 1).all()
    assert np.allclose(light_set.total_rgb, exact_total(radiance), rtol=1e-9)
    for light in light_set.lights:
        if light.strength > 0:
            assert_direction_inside_region(light, width, height)


@given(st.integers(2, 16), st.data())
@settings(deadline=None)
def test_single_bright_pixel_gives_a_light_pointing_at_it(height, data):
    width = 2 * height
    row, column = data.draw(st.integers(0, height - 1)), data.draw(st.integers(0, width - 1))
    radiance = np.zeros((height, width, 3), np.float32)
    radiance[row, column] = (5.0, 4.0, 3.0)
    light_set = extract_lights(radiance, data.draw(st.integers(1, min(32, height * width))))
    brightest = max(light_set.lights, key=lambda light: light.strength)
    assert np.allclose(brightest.direction, pixel_direction(column + 0.5, row + 0.5, width, height), atol=1e-6)
    assert np.allclose(brightest.rgb, np.array([5.0, 4.0, 3.0]) * row_solid_angles(height, width)[row])
    assert np.allclose(brightest.color, np.array([5.0, 4.0, 3.0]) / (0.2126 * 5 + 0.7152 * 4 + 0.0722 * 3))
    dark = [light for light in light_set.lights if light is not brightest]
    assert all(light.strength == 0 and light.color == (1.0, 1.0, 1.0) for light in dark)


@pytest.mark.parametrize("count", [64, 128, 256])
def test_uniform_probe_gives_equal_lights_spread_over_the_sphere(count):
    radiance = np.ones((256, 512, 3), np.float32)
    light_set = extract_lights(radiance, count)
    assert np.allclose(light_set.total_rgb, exact_total(radiance), rtol=1e-9)
    assert np.allclose(light_set.total_rgb, 4 * np.pi, rtol=1e-4)  # midpoint-rule sin(theta) at 256 rows
    strengths = np.array([light.strength for light in light_set.lights])
    assert strengths.max() / strengths.min() < 1.10
    assert np.linalg.norm(np.mean([light.direction for light in light_set.lights], axis=0)) < 0.05
    assert np.isclose(sum(light.solid_angle for light in light_set.lights), 4 * np.pi, rtol=1e-4)


def test_odd_count_splits_the_brightest_regions_first():
    radiance = np.ones((64, 128, 3), np.float32)
    radiance[:, 64:] *= 10.0  # the right half (azimuths pointing to -Y) is ten times brighter
    energy_map = EnergyMap(radiance)
    two = median_cut_regions(energy_map, 2)
    three = median_cut_regions(energy_map, 3)
    brighter = max(two, key=lambda r: energy_map.region_energy(*r))
    assert brighter not in three and (set(two) - {brighter}) <= set(three)


def test_first_cut_halves_the_energy_along_the_longer_side():
    radiance = np.ones((32, 64, 3), np.float32)
    regions = median_cut_regions(EnergyMap(radiance), 2)
    assert sorted(regions) == [(0, 0, 32, 32), (32, 0, 64, 32)]


def test_a_strip_one_pixel_wide_is_cut_the_other_way():
    radiance = np.ones((8, 1, 3), np.float32)
    regions = median_cut_regions(EnergyMap(radiance), 8)
    assert sorted(regions) == [(0, y, 1, y + 1) for y in range(8)]


def test_rotation_and_strength_apply_to_directions_and_energies():
    radiance = np.random.default_rng(1).random((32, 64, 3), dtype=np.float32)
    plain = extract_lights(radiance, 16)
    from addon.core.sphere import euler_xyz_matrix
    rotation = (20.0, -35.0, 110.0)
    turned = extract_lights(radiance, 16, rotation_euler_deg=rotation, strength_scale=2.5)
    matrix = euler_xyz_matrix(rotation)
    for a, b in zip(plain.lights, turned.lights):
        assert np.allclose(matrix @ np.array(b.direction), a.direction, atol=1e-12)
        assert np.allclose(b.rgb, np.array(a.rgb) * 2.5) and b.region == a.region
    assert turned.rotation_euler_deg == rotation and turned.strength_scale == 2.5


def test_count_outside_the_pixel_range_is_refused():
    radiance = np.ones((2, 4, 3), np.float32)
    for count in (0, 9):
        with pytest.raises(ValueError, match="between 1 and 8"):
            extract_lights(radiance, count)
    assert len(extract_lights(radiance, 8).lights) == 8


@pytest.mark.parametrize("options, message", [
    ({"rotation_euler_deg": (float("nan"), 0.0, 0.0)}, "rotation .* must be finite"),
    ({"lookup_matrix": np.full((3, 3), np.nan)}, "lookup matrix must be finite and invertible"),
    ({"lookup_matrix": np.zeros((3, 3))}, "lookup matrix must be finite and invertible"),
    ({"strength_scale": 0.0}, "strength must be a positive finite number, got 0.0"),
    ({"strength_scale": float("nan")}, "strength must be a positive finite number, got nan"),
    ({"strength_scale": float("inf")}, "strength must be a positive finite number, got inf"),
    ({"strength_scale": 1e308}, "overflow to infinity"),
])
def test_numbers_that_would_give_non_finite_lights_are_refused(options, message):
    radiance = np.full((4, 8, 3), 1e3, np.float32)
    with pytest.raises(ValueError, match=message):
        extract_lights(radiance, 4, **options)


def brute_force_median_cut(energy, count):
    """The README's median cut from first principles: every candidate cut's halves summed
    pixel by pixel in float64, rounds of cuts across each region's longest side on the
    sphere, the brightest regions first in a last, partial round."""
    energy = energy.astype(np.float64)
    height, width = energy.shape
    regions = [(0, 0, width, height)]

    def region_energy(region):
        x0, y0, x1, y1 = region
        return energy[y0:y1, x0:x1].sum()

    def split(region):
        x0, y0, x1, y1 = region
        middle_theta = math.pi * (y0 + y1) / (2.0 * height)
        across_columns = x1 - x0 > 1 and (y1 - y0 == 1 or (x1 - x0) * (2 * math.pi / width) * math.sin(middle_theta)
                                           >= (y1 - y0) * math.pi / height)
        total = region_energy(region)
        cuts = list(range(x0 + 1, x1) if across_columns else range(y0 + 1, y1))
        before = [energy[y0:y1, x0:cut].sum() if across_columns else energy[y0:cut, x0:x1].sum() for cut in cuts]
        imbalance = np.abs(2.0 * np.array(before) - total)
        tied = [cuts[k] for k, value in enumerate(imbalance) if value <= imbalance.min() + 1e-12 * total]
        middle = (x0 + x1) / 2.0 if across_columns else (y0 + y1) / 2.0
        cut = min(tied, key=lambda cut: abs(cut - middle))
        if across_columns:
            return [(x0, y0, cut, y1), (cut, y0, x1, y1)]
        return [(x0, y0, x1, cut), (x0, cut, x1, y1)]

    while len(regions) < count:
        splittable = [k for k, (x0, y0, x1, y1) in enumerate(regions) if (x1 - x0) * (y1 - y0) > 1]
        if count - len(regions) < len(splittable):
            splittable = sorted(splittable, key=lambda k: -region_energy(regions[k]))[:count - len(regions)]
        regions = [half for k, region in enumerate(regions) for half in (split(region) if k in splittable else [region])]
    return regions


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(generic_probes(max_height=10), st.data())
def test_regions_match_a_brute_force_median_cut(radiance, data):
    energy_map = EnergyMap(radiance)
    count = data.draw(st.integers(1, radiance.shape[0] * radiance.shape[1]))
    assert median_cut_regions(energy_map, count) == brute_force_median_cut(energy_map.energy, count)


@pytest.mark.parametrize("name", ["probulator/grace.hdr", "polyhaven_1k/noon_grass_1k.hdr"])
def test_real_probe_regions_match_a_brute_force_median_cut(shared_probe, name):
    radiance = block_average(prepare_radiance(read_probe_pixels(shared_probe(name))), 4)
    energy_map = EnergyMap(radiance)
    for count in (7, 64):
        assert median_cut_regions(energy_map, count) == brute_force_median_cut(energy_map.energy, count)
