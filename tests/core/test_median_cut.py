import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from addon.core.energy import EnergyMap
from addon.core.extract import extract_lights
from addon.core.lights import region_lights
from addon.core.median_cut import median_cut_regions, split_at_median
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from tests.core import oracles
from tests.core.invariants import coverage, exact_total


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


class CodeSplits:
    """The code's own cut of each region as median_cut_regions makes it: split_at_median given the
    cumulative energy the region inherited from its parent's cut. A replay that follows these
    takes the code's side of every rounding-level tie; the oracle still judges each cut."""

    def __init__(self, energy_map):
        self.energy_map, self.inherited = energy_map, {}

    def __call__(self, region):
        split = split_at_median(self.energy_map, region, self.inherited.pop(region, None))
        self.inherited.update(split)
        return tuple(half for half, _ in split)


FIXED_SHAPES = [(1, 2), (1, 7), (5, 1), (8, 3), (2, 4), (3, 6), (4, 8), (5, 9), (6, 12), (7, 14), (8, 16)]


def fixed_probe(height, width, pattern):
    """Deterministic small probes that exercise every rule: random light, black columns (ties),
    one bright pixel, a uniform sky and a bright band."""
    rng = np.random.default_rng(height * 100 + width)
    radiance = (rng.random((height, width, 3)) ** 4 * 100.0).astype(np.float32)
    if pattern == "black columns":
        radiance *= (np.arange(width) % 3 == 1)[None, :, None]
    elif pattern == "one pixel":
        radiance[:] = 0.0
        radiance[rng.integers(height), rng.integers(width)] = (5.0, 4.0, 3.0)
    elif pattern == "uniform":
        radiance[:] = 1.0
    elif pattern == "band":
        radiance[:] = 0.01
        radiance[height // 3] = 50.0
    return radiance


def assert_extraction_matches_the_oracles(radiance, count):
    energy_map = EnergyMap(radiance)
    assert energy_map.energy.dtype == np.float32  # 4 bytes a pixel: the median cut's memory budget
    # float32 energies: 1e-6 relative, and a few float32 subnormal steps for the darkest pixels
    np.testing.assert_allclose(energy_map.energy, oracles.pixel_energy(radiance), rtol=1e-6, atol=1e-44)
    regions = median_cut_regions(energy_map, count)
    oracles.assert_median_cut(energy_map.energy, regions, count, CodeSplits(energy_map))
    total = float(energy_map.energy.sum(dtype=np.float64))
    for region in regions:
        assert energy_map.region_energy(*region) == pytest.approx(
            oracles.rectangle_sum(energy_map.energy, region), rel=1e-12, abs=1e-12 * total)
    light_set = extract_lights(radiance, count)
    assert [light.region for light in light_set.lights] == regions
    oracles.assert_lights_match(radiance, light_set)


@pytest.mark.parametrize("pattern", ["random", "black columns", "one pixel", "uniform", "band"])
@pytest.mark.parametrize("height, width", FIXED_SHAPES)
def test_fixed_probes_match_the_brute_force_median_cut(height, width, pattern):
    radiance = fixed_probe(height, width, pattern)
    for count in sorted({1, 2, 3, 5, 8, 13, height * width // 2 + 1, height * width} - {0}):
        if count <= height * width:
            assert_extraction_matches_the_oracles(radiance, count)


@given(probes())
def test_hypothesis_probes_match_the_brute_force_median_cut(case):
    radiance, count = case
    height, width = radiance.shape[:2]
    assert_extraction_matches_the_oracles(radiance, count)
    light_set = extract_lights(radiance, count)
    assert len(light_set.lights) == count
    assert (coverage([l.region for l in light_set.lights], height, width) == 1).all()
    assert np.allclose(light_set.total_rgb, exact_total(radiance), rtol=1e-9, atol=1e-300)


@given(probes(), st.data())
def test_region_energy_of_any_rectangle_is_its_pixel_sum(case, data):
    radiance, _ = case
    energy_map = EnergyMap(radiance)
    x0 = data.draw(st.integers(0, energy_map.width - 1))
    y0 = data.draw(st.integers(0, energy_map.height - 1))
    region = (x0, y0, data.draw(st.integers(x0 + 1, energy_map.width)), data.draw(st.integers(y0 + 1, energy_map.height)))
    total = float(energy_map.energy.sum(dtype=np.float64))
    expected = oracles.rectangle_sum(oracles.pixel_energy(radiance), region)
    float32_steps = 1e-44 * oracles.area(region)  # the energies are float32: subnormal pixels lose digits
    assert energy_map.region_energy(*region) == pytest.approx(expected, rel=1e-6, abs=1e-12 * total + float32_steps)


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
    energy_map = EnergyMap(radiance)
    oracles.assert_median_cut(energy_map.energy, [light.region for light in light_set.lights], count,
                              CodeSplits(energy_map))


@given(st.integers(2, 16), st.data())
@settings(deadline=None)
def test_single_bright_pixel_gives_a_light_pointing_at_it(height, data):
    width = 2 * height
    row, column = data.draw(st.integers(0, height - 1)), data.draw(st.integers(0, width - 1))
    radiance = np.zeros((height, width, 3), np.float32)
    radiance[row, column] = (5.0, 4.0, 3.0)
    light_set = extract_lights(radiance, data.draw(st.integers(1, min(32, height * width))))
    brightest = max(light_set.lights, key=lambda light: light.strength)
    theta, phi = np.pi * (row + 0.5) / height, np.pi - 2 * np.pi * (column + 0.5) / width
    pixel = (np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta))
    assert np.allclose(brightest.direction, pixel, atol=1e-9)
    solid_angle = (2 * np.pi / width) * (np.pi / height) * np.sin(theta)
    assert np.allclose(brightest.rgb, np.array([5.0, 4.0, 3.0]) * solid_angle, rtol=1e-12)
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
    """A Mapping rotation of (90, 90, 90) degrees, worked out by hand: Rx(90) takes (x, y, z) to
    (x, -z, y), Ry(90) to (z, y, -x), Rz(90) to (-y, x, z); applied X first, then Y, then Z:
    (x, y, z) -> (x, -z, y) -> (y, -z, -x) -> (z, y, -x). A light's world direction is
    R^-1 (image direction), and R^-1 takes (a, b, c) to (-c, b, a). A wrong sign of any axis or
    the reverse order gives another matrix."""
    radiance = np.random.default_rng(1).random((8, 16, 3), dtype=np.float32)
    turned = extract_lights(radiance, 16, rotation_euler_deg=(90.0, 90.0, 90.0), strength_scale=2.5)
    to_world = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    oracles.assert_lights_match(radiance, turned, to_world=to_world, strength_scale=2.5)
    assert turned.rotation_euler_deg == (90.0, 90.0, 90.0) and turned.strength_scale == 2.5


def test_a_stretched_lookup_gives_unit_directions_through_its_inverse():
    """A lookup matrix that is no rotation (a Mapping scale of (1, 1, 2), say): a light's world
    direction is M^-1 (image direction), normalised again."""
    radiance = fixed_probe(6, 12, "random")
    lookup = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]) @ oracles.euler_xyz(10, 20, 30)
    light_set = extract_lights(radiance, 8, lookup_matrix=lookup)
    assert (light_set.width, light_set.height, light_set.method) == (12, 6, "median-cut")
    oracles.assert_lights_match(radiance, light_set, to_world=np.linalg.inv(lookup))


def test_region_lights_default_to_the_image_frame_and_strength_one():
    radiance = fixed_probe(4, 8, "random")
    regions = median_cut_regions(EnergyMap(radiance), 5)
    light_set = extract_lights(radiance, 5)
    assert region_lights(radiance, regions) == light_set.lights
    oracles.assert_lights_match(radiance, light_set)


def test_unknown_method_is_refused_by_name():
    with pytest.raises(ValueError) as error:
        extract_lights(np.ones((2, 4, 3), np.float32), 2, method="k-means")
    assert str(error.value) == "unknown method 'k-means'; choose from median-cut, variance, fit"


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


def test_refusals_of_the_lookup_and_the_strength_carry_the_whole_message():
    radiance = np.full((4, 8, 3), 1e3, np.float32)
    with pytest.raises(ValueError) as error:
        extract_lights(radiance, 4, lookup_matrix=np.diag([1.0, 0.0, 1.0]))
    assert str(error.value) == "the lookup matrix must be finite and invertible"
    with pytest.raises(ValueError) as error:
        extract_lights(radiance, 4, lookup_matrix=oracles.euler_xyz(20.0, 0.0, 0.0), horizon_split=True)
    assert str(error.value) == ("a horizon split needs a lookup that keeps the world's up axis (no rotation, or a "
                                "turn about Z only); this one tilts it")
    with pytest.raises(ValueError) as error:
        extract_lights(radiance, 4, strength_scale=1e308)
    assert str(error.value) == ("strength 1e+308 makes the lights' irradiance overflow to infinity; "
                                "use a smaller strength")


def test_an_overflowing_strength_is_refused_without_numpy_warnings():
    """1e308 x 1e3 overflows in the sums, and inf / inf is invalid in the colours: both are expected
    and refused as one error, so NumPy must not also warn about them."""
    radiance = np.full((4, 8, 3), 1e3, np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="overflow to infinity"):
            extract_lights(radiance, 4, strength_scale=1e308)


def test_a_float32_lookup_matrix_is_used_in_double_precision():
    """The lights of a float32 matrix are those of the same numbers in float64, to the last bit:
    the matrix is inverted in float64, not in float32 (which would turn directions by ~1e-7)."""
    radiance = fixed_probe(6, 12, "random")
    lookup = oracles.euler_xyz(10.0, 20.0, 30.0).astype(np.float32)
    assert extract_lights(radiance, 5, lookup_matrix=lookup).lights == extract_lights(
        radiance, 5, lookup_matrix=lookup.astype(np.float64)).lights


def test_a_kept_energy_map_cuts_again_without_summing_the_regions_it_already_summed(monkeypatch):
    """The add-on keeps a world's energy map: a rerun with fewer lights finds every cumulative energy it
    needs remembered, and with more, the same regions as a fresh map, whatever the memory's bound."""
    from addon.core import energy

    radiance = np.random.default_rng(41).random((64, 128, 3), dtype=np.float32) ** 6
    kept = EnergyMap(radiance)
    assert median_cut_regions(kept, 64) == median_cut_regions(EnergyMap(radiance), 64)

    def no_pass(*region):
        raise AssertionError(f"region {region} summed again")

    monkeypatch.setattr(kept, "column_profile", no_pass)
    monkeypatch.setattr(kept, "row_profile", no_pass)
    for count in (1, 5, 16, 33, 64):
        assert median_cut_regions(kept, count) == median_cut_regions(EnergyMap(radiance), count)
    monkeypatch.setattr(energy, "REMEMBERED_CUMULATIVES", 3)
    small = EnergyMap(radiance)
    for count in (16, 200, 7):
        assert median_cut_regions(small, count) == median_cut_regions(EnergyMap(radiance), count)
        assert len(small.cumulatives) <= 3
