"""Sun angles: the region's cone, the cone its energy is spread over, and the rule that picks one."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.extract import extract_lights
from addon.core.lights import sun_angle, sun_strength
from addon.core.sphere import pixel_direction


def cap_probe(half_angle, height=512):
    """Radiance 1 in the rows whose centre lies within ``half_angle`` of the north pole, 0 below."""
    theta = np.pi * (np.arange(height) + 0.5) / height
    radiance = np.zeros((height, 2 * height, 3), np.float32)
    radiance[theta < half_angle] = 1.0
    return radiance


@pytest.mark.parametrize("half_angle_deg", [5.0, 20.0, 45.0, 80.0])
def test_light_spread_evenly_over_a_cap_gets_the_cap_as_its_spread(half_angle_deg):
    """A uniform cap of half-angle a has mean cosine (1 + cos a) / 2 to its axis (cos theta is uniform on
    [cos a, 1] for directions uniform in solid angle), so the one light of a cap probe has spread 2a.
    The cap is made of whole rows, so its true edge is the boundary between the last lit row and
    the next: half a row (pi / 2H) of slack."""
    height = 512
    radiance = cap_probe(np.radians(half_angle_deg), height)
    rows = int(np.count_nonzero(radiance[:, 0, 0]))
    edge = np.pi * rows / height  # the lit rows end here
    light = extract_lights(radiance, 1).lights[0]
    np.testing.assert_allclose(light.direction, (0.0, 0.0, 1.0), atol=1e-9)
    assert light.spread_angle == pytest.approx(2 * edge, abs=2 * np.pi / height)


def test_two_equal_points_spread_over_the_cone_of_their_mean_cosine():
    """Two equal pixels on one row, 2g apart seen from the light between them: the mean cosine is cos g,
    so the spread is 2 acos(2 cos g - 1), worked out here from the pixel directions alone."""
    height, width = 32, 64
    radiance = np.zeros((height, width, 3), np.float32)
    row = 9
    radiance[row, 20] = radiance[row, 28] = 7.0
    light = extract_lights(radiance, 1).lights[0]
    a, b = pixel_direction(20.5, row + 0.5, width, height), pixel_direction(28.5, row + 0.5, width, height)
    half_gap = np.arccos(np.dot(a, b)) / 2.0
    assert light.spread_angle == pytest.approx(2 * np.arccos(2 * np.cos(half_gap) - 1), rel=1e-9)
    assert light.spread_angle < light.angle  # the light comes from two points, not the whole sphere


def test_a_single_bright_pixel_has_no_spread_and_a_black_region_none_either():
    radiance = np.zeros((16, 32, 3), np.float32)
    radiance[3, 7] = 2.0
    lights = extract_lights(radiance, 4).lights
    bright = max(lights, key=lambda light: light.strength)
    assert bright.spread_angle == pytest.approx(0.0, abs=1e-6)
    assert all(light.spread_angle == 0.0 for light in lights if light.strength == 0.0)


def test_a_uniform_sphere_spreads_as_wide_as_a_sun_can_be():
    light = extract_lights(np.ones((64, 128, 3), np.float32), 1).lights[0]
    assert light.spread_angle == pytest.approx(2 * np.pi, abs=0.05)  # mean cosine 0: the whole sphere
    assert sun_angle(light, "spread") == pytest.approx(np.pi)  # Blender's suns stop at 180 degrees


@settings(max_examples=30, deadline=None)
@given(st.floats(0.0, 3.0), st.sampled_from(["hard", "region", "spread"]))
def test_the_rule_picks_and_scales_one_angle(scale, rule):
    radiance = np.random.default_rng(7).random((16, 32, 3)).astype(np.float32) ** 6
    for light in extract_lights(radiance, 8).lights:
        size = {"hard": 0.0, "region": light.angle, "spread": light.spread_angle}[rule]
        assert sun_angle(light, rule, scale) == pytest.approx(min(size * scale, np.pi))


def test_the_angle_is_unscaled_by_default():
    radiance = np.random.default_rng(7).random((16, 32, 3)).astype(np.float32) ** 6
    for light in extract_lights(radiance, 32).lights:
        assert max(light.angle, light.spread_angle) < np.pi / 2  # so that twice either is still below pi
        assert sun_angle(light, "region") == light.angle
        assert sun_angle(light, "spread") == light.spread_angle
        assert sun_angle(light, "hard") == 0.0


def test_an_unknown_rule_is_refused():
    light = extract_lights(np.ones((4, 8, 3), np.float32), 1).lights[0]
    with pytest.raises(ValueError, match="sun angle rule"):
        sun_angle(light, "soft")


@given(st.floats(0.0, np.pi))
def test_a_soft_suns_strength_is_its_light_times_the_mean_cosine_over_its_cone(angle):
    """A Blender sun of Strength S and angle 2a has uniform radiance S / (pi sin^2 a) over its cone
    (docs/algorithm.md), so its light summed over directions is S times the cone's solid angle over pi sin^2 a;
    sun_strength must make that sum the light's own. The sum is integrated here by the midpoint rule
    over the cone's polar angle, independently of sun_strength's closed form."""
    half = angle / 2.0
    strength = sun_strength(2.5, angle)
    if half < 1e-6:
        assert strength == pytest.approx(2.5, rel=1e-12)
        return
    steps = 4096
    theta = (np.arange(steps) + 0.5) * half / steps
    solid_angle = 2.0 * np.pi * np.sum(np.sin(theta)) * half / steps
    assert strength * solid_angle / (np.pi * np.sin(half) ** 2) == pytest.approx(2.5, rel=1e-6)
