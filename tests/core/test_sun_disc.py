"""A sun disc as a point of light in a lat-long map, and the integrals over a window of the sky."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.pipeline import derive_world, world_lights
from addon.core.probe import ProbeError
from addon.core.sphere import direction_from_angles, row_solid_angles
from addon.core.sun_disc import add_point_light, sky_sun_direction, window_centroid, window_irradiance
from addon.core.world_mix import MapSource

directions = st.tuples(st.floats(0.0, math.pi), st.floats(-math.pi, math.pi)).map(
    lambda angles: direction_from_angles(*angles))


def _energy(radiance):
    height, width = radiance.shape[:2]
    return np.einsum("i,ijc->c", row_solid_angles(height, width), radiance.astype(np.float64))


def _mean_direction(radiance):
    """Energy-weighted mean direction of every pixel centre, summed by brute force."""
    height, width = radiance.shape[:2]
    theta = math.pi * (np.arange(height) + 0.5) / height
    phi = math.pi - 2.0 * math.pi * (np.arange(width) + 0.5) / width
    weights = row_solid_angles(height, width)[:, None] * radiance.sum(axis=2)
    mean = np.einsum("ij,ijk->k", weights, direction_from_angles(theta[:, None], phi[None, :]))
    return mean / np.linalg.norm(mean)


@settings(max_examples=60, deadline=None)
@given(directions, st.sampled_from([(8, 16), (32, 64), (64, 128)]), st.floats(0.01, 1e4))
def test_point_light_adds_exactly_its_irradiance_at_its_direction(direction, shape, irradiance):
    background = np.zeros((*shape, 3), np.float32)
    lit = add_point_light(background, direction, (irradiance, 2.0 * irradiance, 0.0))
    np.testing.assert_allclose(_energy(lit), [irradiance, 2.0 * irradiance, 0.0], rtol=1e-5)
    assert np.count_nonzero(lit.sum(axis=2)) <= 4
    pixel_degrees = 180.0 / shape[0]
    away = math.degrees(math.acos(min(1.0, float(_mean_direction(lit) @ direction))))
    # bilinear shares keep the mean direction to second order in the pixel size; near the poles the
    # rows' pixels shrink, so allow the whole pixel there
    polar = abs(direction[2]) > math.cos(math.radians(2.0 * pixel_degrees))
    assert away < (pixel_degrees if polar else 0.1 * pixel_degrees)


def test_point_light_keeps_the_map_and_refuses_bad_input():
    radiance = np.full((4, 8, 3), 0.5, np.float32)
    lit = add_point_light(radiance, (1.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert np.all(radiance == 0.5) and lit.dtype == np.float32
    with pytest.raises(ProbeError, match="irradiance"):
        add_point_light(radiance, (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0))
    with pytest.raises(ProbeError, match="direction"):
        add_point_light(radiance, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))


def test_window_irradiance_of_a_uniform_window_is_its_solid_angle():
    bottom, top, span = math.radians(10.0), math.radians(25.0), math.radians(7.0)
    radiance = np.full((13, 11, 3), 2.0, np.float32)
    solid_angle = span * (math.sin(top) - math.sin(bottom))  # by hand: the integral of cos(latitude)
    np.testing.assert_allclose(window_irradiance(radiance, (bottom, top), span), 2.0 * solid_angle, rtol=1e-12)


def test_window_centroid_finds_a_lone_bright_pixel():
    radiance = np.zeros((9, 9, 3))
    radiance[2, 6] = 1.0
    bottom, top, left, right = 0.1, 0.4, 1.0, 1.3
    latitude, azimuth = top + (bottom - top) * 2.5 / 9, left + (right - left) * 6.5 / 9
    expected = [math.cos(latitude) * math.cos(azimuth), math.cos(latitude) * math.sin(azimuth), math.sin(latitude)]
    np.testing.assert_allclose(window_centroid(radiance, (bottom, top), (left, right)), expected, atol=1e-12)


def test_sky_sun_direction_by_hand():
    np.testing.assert_allclose(sky_sun_direction(0.0, 0.0), [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(sky_sun_direction(0.0, math.pi / 2.0), [1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(sky_sun_direction(math.pi / 2.0, 1.0), [0.0, 0.0, 1.0], atol=1e-15)


def test_pipeline_adds_a_point_light_in_the_map_frame():
    """A quarter turn about Z as the map's lookup: the point light given in world directions lands where
    the world direction is looked up, and carries its irradiance into the lights."""
    radiance = np.full((32, 64, 3), 0.01, np.float32)
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sun = np.array([math.cos(0.3), 0.0, math.sin(0.3)])
    made = world_lights(derive_world([MapSource(radiance, 1.0, quarter)], point_lights=[(sun, (5.0, 5.0, 5.0))]), 1,
                        "median-cut")
    [light] = made.light_set.lights
    background = _energy(radiance)[0]
    assert light.rgb[0] == pytest.approx(5.0 + background, rel=1e-4)
    assert np.linalg.norm(light.direction - sun) < 0.05  # a faint uniform sky pulls it to the centre a little
