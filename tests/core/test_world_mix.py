"""Several lat-long maps as one world map (addon/core/world_mix.py)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core import world_mix
from addon.core.probe import ProbeError
from addon.core.sphere import euler_xyz_matrix
from addon.core.world_mix import INTERPOLATIONS, MapSource, mix_world_maps, resample, sample_lat_long

from . import oracles
from .invariants import exact_total

angles = st.floats(-180.0, 180.0, allow_nan=False)
rotations = st.tuples(angles, angles, angles)
weights = st.floats(0.05, 20.0)


def cycles_texel_lookup(radiance, direction, interpolation):
    """One lookup written straight from Cycles' CPU kernel (image.h), on the image as Cycles
    stores it (bottom row first) with u, v from the verified equirectangular mapping."""
    image = radiance[::-1]
    height, width = image.shape[:2]
    x, y, z = np.asarray(direction, float) / np.linalg.norm(direction)
    u = 0.5 - math.atan2(y, x) / (2 * math.pi)
    v = 0.5 + math.asin(z) / math.pi
    if interpolation == "Closest":
        return image[math.floor(v * height) % height, math.floor(u * width) % width]
    fx, fy = u * width - 0.5, v * height - 0.5
    ix, iy = math.floor(fx), math.floor(fy)
    tx, ty = fx - ix, fy - iy
    if interpolation == "Linear":
        taps_x, taps_y = [(ix, 1 - tx), (ix + 1, tx)], [(iy, 1 - ty), (iy + 1, ty)]
    else:
        def spline(t):  # Cycles' SET_CUBIC_SPLINE_WEIGHTS, in its own Horner form
            return [(((-1 / 6) * t + 0.5) * t - 0.5) * t + 1 / 6, ((0.5 * t - 1) * t) * t + 2 / 3,
                    ((-0.5 * t + 0.5) * t + 0.5) * t + 1 / 6, (1 / 6) * t * t * t]
        taps_x = [(ix + k - 1, w) for k, w in enumerate(spline(tx))]
        taps_y = [(iy + k - 1, w) for k, w in enumerate(spline(ty))]
    return sum(wy * wx * image[row % height, column % width].astype(float)
               for row, wy in taps_y for column, wx in taps_x)


def random_image(seed, height, width=None):
    return np.random.default_rng(seed).random((height, width or 2 * height, 3), dtype=np.float32) * 4.0


def dipole_image(axis, height):
    """Radiance 1 + 0.9 (axis . d) at every pixel centre: its irradiance is known in closed form."""
    width = 2 * height
    theta = np.pi * (np.arange(height) + 0.5) / height
    phi = np.pi - 2 * np.pi * (np.arange(width) + 0.5) / width
    directions = np.stack([np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi),
                           np.cos(theta)[:, None] * np.ones(width)], axis=2)
    return np.repeat((1.0 + 0.9 * directions @ axis)[:, :, None], 3, axis=2).astype(np.float32)


def discrete_irradiance(radiance, lookup_matrix, normal):
    """sum L * dw * max(0, n . w) over the pixels of a map with the given lookup, brute force."""
    height, width = radiance.shape[:2]
    total = 0.0
    for i in range(height):
        theta = math.pi * (i + 0.5) / height
        solid_angle = (2 * math.pi / width) * (math.pi / height) * math.sin(theta)
        for j in range(width):
            phi = math.pi - 2 * math.pi * (j + 0.5) / width
            image_direction = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi),
                                        math.cos(theta)])
            world = np.linalg.solve(lookup_matrix, image_direction)
            world /= np.linalg.norm(world)
            total += float(radiance[i, j, 1]) * solid_angle * max(0.0, float(normal @ world))
    return total


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
def test_sampling_matches_cycles_texel_lookup(interpolation):
    image = random_image(1, 5, 12)  # odd sizes catch an off-by-one in either axis
    directions = np.random.default_rng(2).normal(size=(200, 3))
    got = sample_lat_long(image, directions, interpolation)
    expected = np.array([cycles_texel_lookup(image, d, interpolation) for d in directions])
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("interpolation", [None, *INTERPOLATIONS])
def test_directions_of_any_float_type_are_looked_up_in_float64(interpolation):
    # float32 directions, converted exactly, then the lookup in float64: far closer than float32's 6e-8
    image = random_image(9, 5, 12)
    directions = np.random.default_rng(10).normal(size=(100, 3)).astype(np.float32)
    got = (sample_lat_long(image, directions) if interpolation is None  # the default is Linear
           else sample_lat_long(image, directions, interpolation))
    expected = np.array([cycles_texel_lookup(image, d.astype(np.float64), interpolation or "Linear")
                         for d in directions])
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def brute_force_resample(radiance, lookup_matrix, width, height, interpolation):
    """Each pixel of the width x height grid: the mean of 2 x 2 lookups at the centres of the
    quarters of its footprint, the two rows of samples weighted by their sin(theta) (solid angle),
    then every channel scaled to the map's own sum L * dw (a rotation: the world sees all of it)."""
    result = np.zeros((height, width, 3))
    for i in range(height):
        thetas = [math.pi * (i + (s + 0.5) / 2) / height for s in range(2)]
        row_weights = [math.sin(theta) / sum(math.sin(t) for t in thetas) for theta in thetas]
        for j in range(width):
            for theta, row_weight in zip(thetas, row_weights):
                for t in range(2):
                    direction = oracles.direction(theta, math.pi - 2 * math.pi * (j + (t + 0.5) / 2) / width)
                    result[i, j] += row_weight / 2 * cycles_texel_lookup(radiance, lookup_matrix @ direction,
                                                                         interpolation)
    wanted, got = exact_total(radiance), exact_total(result)
    return result * np.where(got > 0.0, wanted / np.where(got > 0.0, got, 1.0), 1.0)


@pytest.mark.parametrize("chunk_pixels", [1, world_mix.CHUNK_PIXELS])
@pytest.mark.parametrize("interpolation", [None, *INTERPOLATIONS])
def test_resampling_matches_a_brute_force_footprint_mean(monkeypatch, interpolation, chunk_pixels):
    monkeypatch.setattr(world_mix, "CHUNK_PIXELS", chunk_pixels)  # 1: a row at a time, the rows in many chunks
    image = random_image(11, 5, 12)
    lookup = euler_xyz_matrix((23.0, 41.0, 7.0))
    got = (resample(image, lookup, 10, 6) if interpolation is None  # the default is Linear
           else resample(image, lookup, 10, 6, interpolation))
    assert got.shape == (6, 10, 3) and got.dtype == np.float32
    expected = brute_force_resample(image, lookup, 10, 6, interpolation or "Linear")
    np.testing.assert_allclose(got, expected, rtol=2e-6, atol=1e-6)


def test_resampling_gathers_at_most_a_chunk_of_samples_at_a_time(monkeypatch):
    gathered = []

    def recording_sample_lat_long(radiance, directions, interpolation="Linear"):
        gathered.append(len(directions))
        return sample_lat_long(radiance, directions, interpolation)

    monkeypatch.setattr(world_mix, "sample_lat_long", recording_sample_lat_long)
    image = random_image(12, 4)
    for chunk_pixels, per_gather in [(1, 10 * 4), (3 * 10 * 4, 3 * 10 * 4), (10 ** 6, 7 * 10 * 4)]:
        # 10 columns x 2 x 2 samples a row: less than a row still takes one row, else whole rows up to the bound
        monkeypatch.setattr(world_mix, "CHUNK_PIXELS", chunk_pixels)
        gathered.clear()
        resample(image, np.eye(3), 10, 7)
        assert max(gathered) == per_gather and sum(gathered) == 7 * 10 * 4


def test_resampling_keeps_each_channels_energy_and_a_black_channel_black():
    # Dim light (sum L * dw below 1 in every channel), nothing at all in green: resampling onto
    # another grid moves some light, which the per-channel scale gives back; green has none to scale.
    image = random_image(13, 6) * np.float32([0.01, 0.0, 0.003])
    got = resample(image, euler_xyz_matrix((30.0, 60.0, 10.0)), 20, 10, "Closest")
    assert np.all(np.isfinite(got)) and not got[:, :, 1].any()
    total = exact_total(got)
    assert total[0] < 1.0 and total[2] < 1.0
    np.testing.assert_allclose(total, exact_total(image), rtol=1e-6)


def test_resampling_radiance_near_the_float32_limit_stays_finite():
    # 3e38 of radiance everywhere (just under float32's 3.4e38): the 2 x 2 mean must not pass the limit.
    # Uniform, it stays uniform, at the level that keeps the 4 x 8 map's sum L * dw on 6 x 12 pixels.
    image = np.full((4, 8, 3), 3e38, np.float32)
    got = resample(image, euler_xyz_matrix((0.0, 0.0, 45.0)), 12, 6)
    level = 3e38 * exact_total(np.ones((4, 8, 1)))[0] / exact_total(np.ones((6, 12, 1)))[0]
    assert level < np.finfo(np.float32).max
    np.testing.assert_allclose(got, level, rtol=1e-5)


def test_one_map_is_passed_through_untouched():
    image = random_image(3, 8)
    lookup = euler_xyz_matrix((10.0, 20.0, 30.0))
    world = mix_world_maps([MapSource(image, 2.5, lookup, "Cubic")])
    assert world.radiance is image and world.strength_scale == 2.5
    np.testing.assert_array_equal(world.lookup_matrix, lookup)


def test_maps_on_one_grid_and_lookup_add_pixel_for_pixel():
    first, second = random_image(4, 8), random_image(5, 8)
    lookup = euler_xyz_matrix((0.0, 0.0, 90.0))
    world = mix_world_maps([MapSource(first, 0.25, lookup), MapSource(second, 0.75, lookup)], (0.1, 0.2, 0.3))
    np.testing.assert_allclose(world.radiance, 0.25 * first + 0.75 * second + np.float32([0.1, 0.2, 0.3]),
                               rtol=1e-6)
    np.testing.assert_array_equal(world.lookup_matrix, lookup)
    assert world.strength_scale == 1.0


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
def test_a_smaller_uniform_map_stays_uniform_and_keeps_its_energy(interpolation):
    large, small = random_image(6, 16), np.full((4, 8, 3), 0.5, np.float32)
    world = mix_world_maps([MapSource(large, 1.0), MapSource(small, 2.0, interpolation=interpolation)])
    assert world.radiance.shape == large.shape
    added = world.radiance - large
    # the same light as the 4 x 8 map's own sum L * dw (4 rows overcount the sphere by 2.6 %, 16 rows by 0.16 %)
    level = 1.0 * exact_total(np.ones((4, 8, 1)))[0] / exact_total(np.ones((16, 32, 1)))[0]
    np.testing.assert_allclose(added, level, rtol=1e-5)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2 ** 16), st.integers(2, 8), rotations, weights,
                          st.sampled_from(INTERPOLATIONS)), min_size=2, max_size=3),
       st.tuples(*[st.floats(0.0, 2.0)] * 3))
def test_energy_is_the_weighted_sum_of_the_maps_energies(maps, constant):
    sources = [MapSource(random_image(seed, height), weight, euler_xyz_matrix(rotation), interpolation)
               for seed, height, rotation, weight, interpolation in maps]
    world = mix_world_maps(sources, constant)
    height, width = world.radiance.shape[:2]
    assert height * width == max(source.radiance.shape[0] * source.radiance.shape[1] for source in sources)
    expected = sum(source.weight * exact_total(source.radiance) for source in sources)
    expected = expected + np.asarray(constant) * exact_total(np.ones((height, width, 1)))
    np.testing.assert_allclose(exact_total(world.radiance), expected, rtol=1e-5)


def test_energy_of_a_stretched_lookup_is_what_the_world_sees():
    # Scale (1, 1, 2) squeezes the map toward the equator: the world sees less of its poles.
    image = random_image(7, 16)
    stretched = np.diag([1.0, 1.0, 2.0])
    world = mix_world_maps([MapSource(image, 1.0, stretched), MapSource(random_image(8, 16), 1.0)])
    alone = mix_world_maps([MapSource(image, 1.0, stretched)])  # solid-angle weighted, no resampling
    expected = exact_total(alone.radiance) + exact_total(random_image(8, 16))
    np.testing.assert_allclose(exact_total(world.radiance), expected, rtol=1e-5)


@settings(max_examples=15, deadline=None)
@given(rotations, rotations, weights, weights, st.sampled_from(INTERPOLATIONS))
def test_each_map_is_seen_through_its_own_lookup(first_rotation, second_rotation, first_weight, second_weight,
                                                 interpolation):
    # Radiance 1 + 0.9 a.d seen through a rotation R has irradiance pi + 0.6 pi (R^T a).n.
    first_axis, second_axis = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.6, 0.8])
    first_lookup, second_lookup = euler_xyz_matrix(first_rotation), euler_xyz_matrix(second_rotation)
    world = mix_world_maps([MapSource(dipole_image(first_axis, 24), first_weight, first_lookup, interpolation),
                            MapSource(dipole_image(second_axis, 16), second_weight, second_lookup, interpolation)])
    for normal in np.eye(3):
        expected = (first_weight * (np.pi + 0.6 * np.pi * (first_lookup.T @ first_axis) @ normal)
                    + second_weight * (np.pi + 0.6 * np.pi * (second_lookup.T @ second_axis) @ normal))
        got = world.strength_scale * discrete_irradiance(world.radiance, world.lookup_matrix, normal)
        assert got == pytest.approx(expected, rel=0.03)  # resampled 16 rows onto 24: up to 2.0 % seen; a wrong turn is off by tens of %


def test_one_map_with_a_uniform_colour_is_the_map_plus_the_colour_in_its_own_frame():
    # A quarter turn about z as a signed permutation: its inverse is exact, so the map is already on
    # the grid in the frame and is added pixel for pixel, not resampled.
    image = random_image(14, 8)
    lookup = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    world = mix_world_maps([MapSource(image, 0.5, lookup, "Closest")], (0.1, 0.2, 0.3))
    np.testing.assert_allclose(world.radiance, 0.5 * image + np.float32([0.1, 0.2, 0.3]), rtol=1e-6)
    np.testing.assert_array_equal(world.lookup_matrix, lookup)
    assert world.strength_scale == 1.0


@pytest.mark.parametrize("shapes, grid", [
    ([(4, 16), (8, 6), (6, 12)], (6, 12)),  # most pixels (72), though neither the tallest nor the widest
    ([(4, 8), (8, 4)], (4, 8)),  # equal pixel counts: the first
    ([(8, 4), (4, 8)], (8, 4)),
])
def test_the_sum_is_sampled_on_the_grid_of_the_map_with_most_pixels(shapes, grid):
    sources = [MapSource(np.full((height, width, 3), 0.5, np.float32), 1.0) for height, width in shapes]
    world = mix_world_maps(sources)
    assert world.radiance.shape == (*grid, 3) and world.radiance.dtype == np.float32
    # each uniform map comes back uniform at the level that keeps its own sum L * dw on the grid
    level = sum(exact_total(source.radiance)[0] for source in sources) / exact_total(np.ones((*grid, 1)))[0]
    np.testing.assert_allclose(world.radiance, level, rtol=1e-5)


@pytest.mark.parametrize("interpolation", INTERPOLATIONS)
def test_a_resampled_map_is_looked_up_with_its_own_interpolation(interpolation):
    # The first map sets the grid and the frame (its lookup is the identity, the lookups differ); the
    # second is turned and smaller, so it is resampled: its 2 x 2 footprint means, taken brute force
    # with its interpolation, scaled to its energy. Closest, Linear and Cubic differ by far more than 1e-5.
    large, small = random_image(15, 6), random_image(16, 4)
    turn = euler_xyz_matrix((23.0, 41.0, 7.0))
    world = mix_world_maps([MapSource(large, 0.5), MapSource(small, 2.0, turn, interpolation)])
    expected = 0.5 * large + 2.0 * brute_force_resample(small, turn, 12, 6, interpolation)
    np.testing.assert_allclose(world.radiance, expected, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(world.lookup_matrix, np.eye(3))


@pytest.mark.parametrize("two_maps", [False, True])
def test_the_world_maps_lookup_is_float64_whatever_the_sources_type(two_maps):
    # The lights are placed through it: a float32 lookup would place them to 1e-7 only.
    lookup = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], np.float32)
    sources = [MapSource(random_image(17, 4), 1.0, lookup)] * (2 if two_maps else 1)
    world = mix_world_maps(sources)
    assert world.lookup_matrix.dtype == np.float64
    np.testing.assert_array_equal(world.lookup_matrix, lookup)


def test_invertibility_is_judged_in_float64():
    # A float32 lookup of uniform scale 1e-16 is invertible, though its determinant 1e-48 is 0 in float32.
    image = random_image(18, 4)
    world = mix_world_maps([MapSource(image, 1.0, np.eye(3, dtype=np.float32) * np.float32(1e-16))])
    assert world.radiance is image  # a uniform scale moves no solid angle


def test_weighted_maps_that_overflow_float32_are_refused_without_a_warning():
    image = np.full((4, 8, 3), 3e38, np.float32)  # twice 3e38 passes float32's 3.4e38
    with pytest.raises(ProbeError) as error, np.errstate(over="raise"):  # a warning would be a second line
        mix_world_maps([MapSource(image, 1.0), MapSource(image, 1.0)])
    assert str(error.value) == ("the weighted probes overflow (their radiance times their weight passes 3.4e38); "
                                "use smaller weights")


GOOD = MapSource(np.ones((4, 8, 3), np.float32), 1.0)


@pytest.mark.parametrize("sources, constant, message", [
    ([], (0, 0, 0), "no light probe to turn into lights"),
    ([GOOD, MapSource(GOOD.radiance, float("nan"))], (0, 0, 0),
     "the weight of probe 2 must be a positive finite number, got nan"),
    ([MapSource(GOOD.radiance, 0.0), GOOD], (0, 0, 0), "the weight of probe 1 must be a positive finite number, got 0.0"),
    ([GOOD, MapSource(GOOD.radiance, -1.0)], (0, 0, 0),
     "the weight of probe 2 must be a positive finite number, got -1.0"),
    ([GOOD, MapSource(GOOD.radiance, 1.0, np.full((3, 3), np.inf))], (0, 0, 0),
     "the lookup matrix of probe 2 must be a finite invertible 3 x 3 matrix"),
    ([MapSource(GOOD.radiance, 1.0, np.zeros((3, 3))), GOOD], (0, 0, 0),
     "the lookup matrix of probe 1 must be a finite invertible 3 x 3 matrix"),
    ([GOOD, MapSource(GOOD.radiance, 1.0, np.eye(2))], (0, 0, 0),
     "the lookup matrix of probe 2 must be a finite invertible 3 x 3 matrix"),
    ([GOOD, MapSource(GOOD.radiance, 1.0, interpolation="Sharp")], (0, 0, 0),
     "unknown interpolation 'Sharp'; choose from Linear, Closest, Cubic, Smart"),
    ([GOOD, GOOD], (float("inf"), 0, 0), "the uniform colour (inf, 0.0, 0.0) must be three finite non-negative numbers"),
    ([GOOD, GOOD], (-1, 0, 0), "the uniform colour (-1.0, 0.0, 0.0) must be three finite non-negative numbers"),
    ([GOOD], (1, 0), "the uniform colour (1.0, 0.0) must be three finite non-negative numbers"),
    ([GOOD, MapSource(GOOD.radiance, 5e-324)], (0, 0, 0),  # float32 would make it 0: the probe would vanish
     "the weight of probe 2, 5e-324, is beyond what single-precision pixels are mixed with (1.18e-38 to 3.4e+38); "
     "use a weight nearer 1"),
    ([MapSource(GOOD.radiance, 1e39), GOOD], (0, 0, 0),  # float32 would make it inf
     "the weight of probe 1, 1e+39, is beyond what single-precision pixels are mixed with (1.18e-38 to 3.4e+38); "
     "use a weight nearer 1"),
])
def test_bad_maps_are_refused(sources, constant, message):
    with pytest.raises(ProbeError) as error:
        mix_world_maps(sources, constant)
    assert str(error.value) == message
