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
from addon.core.sphere import column_azimuths, pixel_direction, row_polar_angles
from addon.core.variance_cut import RegionVariance, variance_cut_regions
from tests.core.invariants import block_average, coverage, exact_total, generic_probes


def brute_force_variance(energy_map, region):
    """The docstring's variance, pixel by pixel: sum E (sin^2 theta (phi - phi_c)^2 + (theta - theta_c)^2)."""
    x0, y0, x1, y1 = region
    energy = energy_map.energy[y0:y1, x0:x1].astype(np.float64)
    theta = row_polar_angles(energy_map.height)[y0:y1, None] * np.ones((1, x1 - x0))
    phi = column_azimuths(energy_map.width)[None, x0:x1] * np.ones((y1 - y0, 1))
    weight = energy * np.sin(theta) ** 2
    if energy.sum() <= 0.0:
        return 0.0
    theta_centre = (energy * theta).sum() / energy.sum()
    phi_centre = (weight * phi).sum() / weight.sum()
    return float((weight * (phi - phi_centre) ** 2).sum() + (energy * (theta - theta_centre) ** 2).sum())


def every_split(region):
    x0, y0, x1, y1 = region
    for x in range(x0 + 1, x1):
        yield (x0, y0, x, y1), (x, y0, x1, y1)
    for y in range(y0 + 1, y1):
        yield (x0, y0, x1, y), (x0, y, x1, y1)


@st.composite
def probes(draw, max_height=10):
    height = draw(st.integers(1, max_height))
    width = draw(st.sampled_from([2 * height, 2 * height, height + 1]))
    values = st.floats(0, 1e4, allow_nan=False, width=32)
    radiance = draw(arrays(np.float32, (height, width, 3), elements=values))
    if draw(st.booleans()):
        radiance *= (np.arange(width) % 4 == 0)[None, :, None]  # black columns: ties in many cuts
    return radiance


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(probes(), st.data())
def test_exactly_count_lights_tile_the_image_and_conserve_energy(radiance, data):
    height, width = radiance.shape[:2]
    count = data.draw(st.integers(1, height * width))
    light_set = extract_lights(radiance, count, method="variance")
    assert light_set.method == "variance"
    assert len(light_set.lights) == count
    assert (coverage([light.region for light in light_set.lights], height, width) == 1).all()
    expected = exact_total(radiance)
    scale = max(float(np.abs(expected).max()), 1e-300)
    assert np.abs(np.array(light_set.total_rgb) - expected).max() <= 1e-9 * scale


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(probes(max_height=6), st.data())
def test_region_variance_and_best_cut_match_brute_force(radiance, data):
    energy_map = EnergyMap(radiance)
    moments = RegionVariance(energy_map)
    x0 = data.draw(st.integers(0, energy_map.width - 1))
    y0 = data.draw(st.integers(0, energy_map.height - 1))
    x1 = data.draw(st.integers(x0 + 1, energy_map.width))
    region = (x0, y0, x1, data.draw(st.integers(y0 + 1, energy_map.height)))
    tolerance = 1e-9 * energy_map.region_energy(0, 0, energy_map.width, energy_map.height) * np.pi ** 2
    variance, energy = moments.variance_and_energy(region)
    assert variance == pytest.approx(brute_force_variance(energy_map, region), rel=1e-7, abs=tolerance)
    assert energy == pytest.approx(energy_map.region_energy(*region), rel=1e-9, abs=tolerance)
    if (region[2] - region[0]) * (region[3] - region[1]) > 1:
        costs = [sum(brute_force_variance(energy_map, half) for half in split) for split in every_split(region)]
        chosen = moments.best_split(region)
        assert chosen in list(every_split(region))
        assert sum(brute_force_variance(energy_map, half) for half in chosen) <= min(costs) * (1 + 1e-7) + tolerance


def test_two_sources_get_one_light_each_where_the_median_cut_splits_the_bright_one():
    radiance = np.zeros((32, 64, 3), np.float32)
    radiance[14:16, 10:12] = 2500.0  # a small source with 80 % of the energy
    radiance[12:20, 40:56] = 20.0  # a broad, dimmer one
    energy_map = EnergyMap(radiance)
    assert (0, 0, 11, 32) in median_cut_regions(energy_map, 2)  # halving the energy cuts the bright source
    light_set = extract_lights(radiance, 2, method="variance")
    left, right = sorted(light_set.lights, key=lambda light: light.region)
    assert 12 <= left.region[2] <= 40
    assert np.dot(left.direction, pixel_direction(11, 15, 64, 32)) > np.cos(np.radians(1))
    assert np.dot(right.direction, pixel_direction(48, 16, 64, 32)) > np.cos(np.radians(3))


def test_the_region_of_largest_variance_is_cut_next():
    radiance = np.zeros((32, 64, 3), np.float32)
    radiance[16, 8] = radiance[16, 20] = 1.0  # left: two sources far apart (large variance)
    radiance[16, 40] = 50.0  # right: one bright point (no variance, more energy)
    radiance[16, 41] = 50.0
    regions = variance_cut_regions(EnergyMap(radiance), 3)
    sources = [next(k for k, (x0, y0, x1, y1) in enumerate(regions) if x0 <= x < x1 and y0 <= 16 < y1)
               for x in (8, 20, 40, 41)]
    assert len({sources[0], sources[1], sources[2]}) == 3 and sources[2] == sources[3]


@pytest.mark.parametrize("count", [1, 2, 5, 17])
def test_single_bright_pixel_gives_a_light_at_that_pixel(count):
    radiance = np.zeros((16, 32, 3), np.float32)
    radiance[3, 25] = (5.0, 4.0, 3.0)
    light_set = extract_lights(radiance, count, method="variance")
    brightest = max(light_set.lights, key=lambda light: light.strength)
    np.testing.assert_allclose(brightest.direction, pixel_direction(25.5, 3.5, 32, 16), atol=1e-9)
    assert sum(light.strength > 0 for light in light_set.lights) == 1


def test_black_probe_is_cut_at_geometric_middles():
    regions = variance_cut_regions(EnergyMap(np.zeros((8, 16, 3), np.float32)), 2)
    assert regions == [(0, 0, 8, 8), (8, 0, 16, 8)]
    tall_region = RegionVariance(EnergyMap(np.zeros((16, 32, 3), np.float32))).best_split((4, 0, 8, 16))
    assert tall_region == ((4, 0, 8, 8), (4, 8, 8, 16))  # its longest side on the sphere is cut
    assert len(variance_cut_regions(EnergyMap(np.zeros((8, 16, 3), np.float32)), 128)) == 128


def test_one_pixel_wide_regions_are_cut_the_other_way():
    radiance = np.random.default_rng(3).random((6, 1, 3)).astype(np.float32)
    regions = variance_cut_regions(EnergyMap(radiance), 6)
    assert sorted(regions) == [(0, y, 1, y + 1) for y in range(6)]


def test_real_probe_invariants(shared_probe):
    radiance = prepare_radiance(read_probe_pixels(shared_probe("probulator/grace.hdr")))
    for count in (1, 64, 300):
        light_set = extract_lights(radiance, count, method="variance")
        assert len(light_set.lights) == count
        assert (coverage([light.region for light in light_set.lights], *radiance.shape[:2]) == 1).all()
        expected = exact_total(radiance)
        assert np.abs(np.array(light_set.total_rgb) - expected).max() < 1e-9 * expected.max()


def brute_force_variance_cut(energy_map, count):
    """The docstring's variance cut from first principles: every candidate cut of either
    axis scored by brute_force_variance of its halves, the region of largest variance cut
    next (then the brighter, then the older), ties within rounding noise to the longest
    side on the sphere, then to the cut nearest the middle."""
    import heapq

    energy = energy_map.energy.astype(np.float64)
    floor_energy = 1e-12 * energy.sum()
    floor_variance = floor_energy * np.pi ** 2

    def key(region):
        x0, y0, x1, y1 = region
        variance, total = brute_force_variance(energy_map, region), energy[y0:y1, x0:x1].sum()
        return (-(variance if variance > floor_variance else 0.0), -(total if total > floor_energy else 0.0))

    def split(region):
        x0, y0, x1, y1 = region
        splits = list(every_split(region))
        costs = np.array([sum(brute_force_variance(energy_map, half) for half in pair) for pair in splits])
        columns = [(k, cut[0][2] - x0, x1 - x0) for k, cut in enumerate(splits) if cut[0][2] != x1]
        rows = [(k, cut[0][3] - y0, y1 - y0) for k, cut in enumerate(splits) if cut[0][2] == x1]
        middle_theta = np.pi * (y0 + y1) / (2.0 * energy_map.height)
        longest_is_width = x1 - x0 > 1 and (y1 - y0 == 1 or (x1 - x0) * (2 * np.pi / energy_map.width)
                                            * np.sin(middle_theta) >= (y1 - y0) * np.pi / energy_map.height)
        for axis in ((columns, rows) if longest_is_width else (rows, columns)):
            tied = [(k, offset, length) for k, offset, length in axis if costs[k] <= costs.min() + floor_variance]
            if tied:
                return splits[min(tied, key=lambda t: abs(t[1] - t[2] / 2.0))[0]]

    finished, heap = [], []
    for order, region in enumerate([(0, 0, energy_map.width, energy_map.height)]):
        heapq.heappush(heap, key(region) + (order, region))
    order = 1
    while len(finished) + len(heap) < count:
        for half in split(heapq.heappop(heap)[3]):
            if (half[2] - half[0]) * (half[3] - half[1]) == 1:
                finished.append(half)
            else:
                heapq.heappush(heap, key(half) + (order, half))
                order += 1
    return sorted(finished + [entry[3] for entry in heap], key=lambda r: (r[1], r[0]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(generic_probes(max_height=7), st.data())
def test_regions_match_a_brute_force_variance_cut(radiance, data):
    energy_map = EnergyMap(radiance)
    count = data.draw(st.integers(1, radiance.shape[0] * radiance.shape[1]))
    assert variance_cut_regions(energy_map, count) == brute_force_variance_cut(energy_map, count)


def test_real_probe_regions_match_a_brute_force_variance_cut(shared_probe):
    radiance = block_average(prepare_radiance(read_probe_pixels(shared_probe("probulator/grace.hdr"))), 4)
    energy_map = EnergyMap(radiance)
    assert variance_cut_regions(energy_map, 24) == brute_force_variance_cut(energy_map, 24)
