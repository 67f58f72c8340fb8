import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from addon.core.energy import EnergyMap
from addon.core.extract import extract_lights
from addon.core.median_cut import median_cut_regions
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from addon.core.sphere import pixel_direction
from addon.core import variance_cut
from addon.core.variance_cut import RegionVariance, variance_cut_regions
from tests.core import oracles
from tests.core.invariants import coverage, exact_total
from tests.core.test_median_cut import fixed_probe


@st.composite
def probes(draw, max_height=10):
    height = draw(st.integers(1, max_height))
    width = draw(st.sampled_from([2 * height, 2 * height, height + 1]))
    values = st.floats(0, 1e4, allow_nan=False, width=32)
    radiance = draw(arrays(np.float32, (height, width, 3), elements=values))
    if draw(st.booleans()):
        radiance *= (np.arange(width) % 4 == 0)[None, :, None]  # black columns: ties in many cuts
    return radiance


def assert_variance_cut_matches_the_oracles(radiance, count):
    energy_map = EnergyMap(radiance)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # black regions' 0 / 0 must be handled, not warned about
        regions = variance_cut_regions(energy_map, count)
    assert regions == sorted(regions, key=lambda r: (r[1], r[0]))  # top to bottom, then left to right
    oracles.assert_variance_cut(energy_map.energy, regions, count)
    light_set = extract_lights(radiance, count, method="variance")
    assert light_set.method == "variance" and sorted(light.region for light in light_set.lights) == sorted(regions)
    oracles.assert_lights_match(radiance, light_set)


@pytest.mark.parametrize("pattern", ["random", "black columns", "one pixel", "uniform", "band"])
@pytest.mark.parametrize("height, width", [(1, 6), (4, 1), (3, 6), (4, 8), (5, 9), (6, 12)])
def test_fixed_probes_match_the_brute_force_variance_cut(height, width, pattern):
    radiance = fixed_probe(height, width, pattern)
    for count in sorted(c for c in {1, 2, 3, 6, height * width // 2 + 1, height * width} if c <= height * width):
        assert_variance_cut_matches_the_oracles(radiance, count)


@settings(max_examples=60)
@given(probes(max_height=6), st.data())
def test_hypothesis_probes_match_the_brute_force_variance_cut(radiance, data):
    height, width = radiance.shape[:2]
    count = data.draw(st.integers(1, height * width))
    assert_variance_cut_matches_the_oracles(radiance, count)
    light_set = extract_lights(radiance, count, method="variance")
    assert (coverage([light.region for light in light_set.lights], height, width) == 1).all()
    expected = exact_total(radiance)
    scale = max(float(np.abs(expected).max()), 1e-300)
    assert np.abs(np.array(light_set.total_rgb) - expected).max() <= 1e-9 * scale


@given(probes(max_height=6), st.data())
def test_region_variance_and_best_cut_match_brute_force(radiance, data):
    energy_map = EnergyMap(radiance)
    moments = RegionVariance(energy_map)
    x0 = data.draw(st.integers(0, energy_map.width - 1))
    y0 = data.draw(st.integers(0, energy_map.height - 1))
    x1 = data.draw(st.integers(x0 + 1, energy_map.width))
    region = (x0, y0, x1, data.draw(st.integers(y0 + 1, energy_map.height)))
    total = float(energy_map.energy.sum(dtype=np.float64))
    floor = oracles.TIE * total * np.pi ** 2
    expected_variance = oracles.region_variance(energy_map.energy, region)
    variance, energy = moments.variance_and_energy(region)
    assert variance == pytest.approx(expected_variance if expected_variance > floor else 0.0, rel=1e-7, abs=floor)
    expected_energy = oracles.rectangle_sum(oracles.pixel_energy(radiance), region)
    float32_steps = 1e-44 * oracles.area(region)  # the energies are float32: subnormal pixels lose digits
    assert energy == pytest.approx(expected_energy if expected_energy > oracles.TIE * total else 0.0, rel=1e-6,
                                   abs=oracles.TIE * total + float32_steps)
    if oracles.area(region) > 1:
        assert moments.best_split(region) == oracles.variance_split(energy_map.energy, region)


@pytest.mark.parametrize("region", [(0, 0, 32, 16), (4, 0, 28, 16), (8, 2, 24, 14)])
def test_the_shorter_side_is_cut_where_that_separates_the_light(region):
    """Two bright pixels one above the other in a region wider than tall (on the sphere): every cut
    between columns leaves both in one half, the cut between their rows separates them."""
    radiance = np.zeros((16, 32, 3), np.float32)
    radiance[4, 15] = radiance[11, 15] = 10.0
    energy_map = EnergyMap(radiance)
    assert oracles.cuts_between_columns(region, 16, 32)
    upper, lower = RegionVariance(energy_map).best_split(region)
    x0, y0, x1, y1 = region
    assert (upper[0], upper[2], lower[0], lower[2]) == (x0, x1, x0, x1) and 5 <= upper[3] == lower[1] <= 11
    assert (upper, lower) == oracles.variance_split(energy_map.energy, region)


def test_the_longer_side_wins_a_tie():
    """Four equal pixels at the corners of a square on the sphere: cutting between the rows or
    between the columns gives the same variance; the longer side (here the width) is cut."""
    radiance = np.zeros((16, 32, 3), np.float32)
    radiance[[7, 7, 8, 8], [12, 19, 12, 19]] = 1.0
    energy_map = EnergyMap(radiance)
    left, right = RegionVariance(energy_map).best_split((0, 0, 32, 16))
    assert left == (0, 0, 16, 16) and right == (16, 0, 32, 16)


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
    # equal regions are cut in the order they were made: the right half before the left half's quarters
    regions = variance_cut_regions(EnergyMap(np.zeros((8, 16, 3), np.float32)), 4)
    assert regions == [(0, 0, 4, 8), (4, 0, 8, 8), (8, 0, 12, 8), (12, 0, 16, 8)]
    tall_region = RegionVariance(EnergyMap(np.zeros((16, 32, 3), np.float32))).best_split((4, 0, 8, 16))
    assert tall_region == ((4, 0, 8, 8), (4, 8, 8, 16))  # its longest side on the sphere is cut
    assert len(variance_cut_regions(EnergyMap(np.zeros((8, 16, 3), np.float32)), 128)) == 128


def test_one_pixel_wide_regions_are_cut_the_other_way():
    radiance = np.random.default_rng(3).random((6, 1, 3)).astype(np.float32)
    regions = variance_cut_regions(EnergyMap(radiance), 6)
    assert sorted(regions) == [(0, y, 1, y + 1) for y in range(6)]


def test_a_real_probe_follows_the_oracle_and_conserves_energy(shared_probe):
    radiance = prepare_radiance(read_probe_pixels(shared_probe("probulator/grace.hdr")))
    energy_map = EnergyMap(radiance)
    oracles.assert_variance_cut(energy_map.energy, variance_cut_regions(energy_map, 24), 24)
    for count in (1, 64, 300):
        light_set = extract_lights(radiance, count, method="variance")
        assert len(light_set.lights) == count
        assert (coverage([light.region for light in light_set.lights], *radiance.shape[:2]) == 1).all()
        expected = exact_total(radiance)
        assert np.abs(np.array(light_set.total_rgb) - expected).max() < 1e-9 * expected.max()


@pytest.mark.parametrize("count", [5, 11, 17])
def test_light_below_the_noise_floor_counts_as_none(count):
    """A background at 1e-14 of a bright pixel is below the 1e-12 floor on energy and variance: the
    probe is cut exactly as if the background were black."""
    faint = np.full((8, 16, 3), 1e-14, np.float32)
    faint[2, 3] = 1.0
    black = np.where(faint == 1.0, faint, 0.0).astype(np.float32)
    assert variance_cut_regions(EnergyMap(faint), count) == variance_cut_regions(EnergyMap(black), count)


class CountingEnergyMap(EnergyMap):
    """An energy map that records every weighted profile (a pass over a region's pixels) made of it."""

    def __init__(self, radiance):
        super().__init__(radiance)
        self.reads = []

    def column_profile(self, x0, y0, x1, y1, row_weights=None):
        if row_weights is not None:
            self.reads.append(("columns", (x0, y0, x1, y1)))
        return super().column_profile(x0, y0, x1, y1, row_weights)

    def row_profile(self, x0, y0, x1, y1, column_weights=None):
        if column_weights is not None:
            self.reads.append(("rows", (x0, y0, x1, y1)))
        return super().row_profile(x0, y0, x1, y1, column_weights)


@pytest.mark.parametrize("lit, region, halves, read", [
    # two lit pixels side by side: only the cut between them leaves no variance; the narrower half is read
    ([(1, 2), (1, 3)], (0, 0, 8, 4), ((0, 0, 3, 4), (3, 0, 8, 4)), ("rows", (0, 0, 3, 4))),
    ([(1, 4), (1, 5)], (0, 0, 8, 4), ((0, 0, 5, 4), (5, 0, 8, 4)), ("rows", (5, 0, 8, 4))),
    # one above the other in a one-column strip: the cut between their rows, the shorter half read
    ([(2, 0), (3, 0)], (0, 0, 1, 8), ((0, 0, 1, 3), (0, 3, 1, 8)), ("columns", (0, 0, 1, 3))),
    ([(4, 0), (5, 0)], (0, 0, 1, 8), ((0, 0, 1, 5), (0, 5, 1, 8)), ("columns", (0, 5, 1, 8))),
])
def test_a_cut_reads_only_its_smaller_half(lit, region, halves, read):
    """The region's own two profiles are read once; the cut then sums the profile across it for the
    smaller half only, and each half keeps both of its profiles, equal to
    those summed afresh, and no others are kept."""
    radiance = np.zeros((8, 16, 3), np.float32)
    for y, x in lit:
        radiance[y, x] = 1.0
    energy_map = CountingEnergyMap(radiance)
    moments = RegionVariance(energy_map)
    assert tuple(half for half, _ in moments.split(region)) == halves
    assert energy_map.reads == [("columns", region), ("rows", region), read]
    assert set(moments.profiles) == set(halves)
    fresh = RegionVariance(EnergyMap(radiance))
    for half in halves:
        scale = fresh.column_moments(half).max() + 1e-300
        np.testing.assert_allclose(moments.column_moments(half), fresh.column_moments(half), rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(moments.row_moments(half), fresh.row_moments(half), rtol=0, atol=1e-12 * scale)
    assert len(energy_map.reads) == 3  # the halves' moments above were kept, not read again


@pytest.mark.parametrize("count", [2, 7, 20, 32])
def test_a_variance_cut_reads_the_image_twice_and_then_one_smaller_half_per_cut(count, monkeypatch):
    """count - 1 cuts, each summing one profile of its smaller half; every other profile is inherited.
    Moments are kept only for regions that may still be cut: none for single pixels."""
    energy_map = CountingEnergyMap(fixed_probe(4, 8, "random"))
    made = []

    class Recorded(RegionVariance):
        def __init__(self, energy_map):
            super().__init__(energy_map)
            made.append(self)

    monkeypatch.setattr(variance_cut, "RegionVariance", Recorded)
    regions = variance_cut_regions(energy_map, count)
    assert len(regions) == count and len(energy_map.reads) == count + 1
    assert set(made[0].profiles) == {r for r in regions if (r[2] - r[0]) * (r[3] - r[1]) > 1}
