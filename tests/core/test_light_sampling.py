"""When Cycles' light tree is kept on: a world that lights reflections, or most light from below the horizon."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from addon.core.light_sampling import below_horizon_share, light_tree_pays, picking_unevenness
from addon.core.lights import Light, LightSet


def light_set(lights):
    """LightSet of (z of the direction, strength) pairs."""
    return LightSet(lights=[Light(direction=(float(np.sqrt(1.0 - z * z)), 0.0, z), rgb=(s, s, s), strength=s,
                                  color=(1.0, 1.0, 1.0), solid_angle=0.1, angle=0.1, region=(0, 0, 1, 1),
                                  centroid_px=(0.5, 0.5), spread_angle=0.0) for z, s in lights],
                    width=2, height=1, method="median-cut", strength_scale=1.0, rotation_euler_deg=(0, 0, 0))


def test_the_share_below_the_horizon_weighs_each_sun_by_its_strength():
    sky_and_ground = light_set([(0.9, 3.0), (0.1, 1.0), (-0.2, 2.0), (-1.0, 2.0)])
    assert below_horizon_share(sky_and_ground) == pytest.approx(4.0 / 8.0)
    assert below_horizon_share(light_set([(0.5, 0.0), (-0.5, 0.0)])) == 0.0  # a black constellation
    assert not light_tree_pays(light_set([(0.7, 5.0), (-0.3, 1.0)]), world_lights=False)  # a sky: 1/6 below
    assert light_tree_pays(light_set([(0.7, 1.0), (-0.3, 5.0)]), world_lights=False)  # Grace's kind: 5/6 below
    assert light_tree_pays(light_set([(0.7, 5.0), (-0.3, 1.0)]), world_lights=True)  # the world needs its picks
    assert not light_tree_pays(light_set([(0.5, 1.0), (-0.5, 1.0)]), world_lights=False)  # half: more is needed


@given(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(0.01, 100.0)), min_size=1, max_size=20))
def test_mirroring_the_sky_swaps_the_shares(lights):
    mirrored = light_set([(-z, s) for z, s in lights])
    on_the_horizon = sum(s for z, s in lights if z == 0.0) / sum(s for _, s in lights)
    assert below_horizon_share(light_set(lights)) + below_horizon_share(mirrored) == pytest.approx(
        1.0 - on_the_horizon, abs=1e-12)


def test_one_sun_holding_most_of_the_light_keeps_the_tree():
    """A baked sky: 63 equal faint suns and one with 60 % of the energy, all above the horizon."""
    sky = light_set([(0.5, 0.4 / 63.0)] * 63 + [(0.3, 0.6)])
    assert picking_unevenness(sky) == pytest.approx(64 * (63 * (0.4 / 63.0) ** 2 + 0.36), rel=1e-12)  # by hand
    assert light_tree_pays(sky, world_lights=False)  # 23.2 against 64 / 8
    assert not light_tree_pays(light_set([(0.5, 1.0)] * 63 + [(0.5, 20.0)]), world_lights=False)  # 64 x 463 / 83^2: 4.3
    assert light_tree_pays(light_set([(0.5, 1.0)] * 15 + [(0.5, 10.0)]), world_lights=False)  # 16 x 115 / 25^2: 2.9
    assert not light_tree_pays(light_set([(0.5, 1.0)] * 15 + [(0.5, 5.0)]), world_lights=False)  # 16 x 40 / 20^2: 1.6


@given(st.lists(st.floats(0.01, 100.0), min_size=1, max_size=30))
def test_unevenness_is_one_for_equal_suns_and_at_most_their_number(strengths):
    unevenness = picking_unevenness(light_set([(0.5, s) for s in strengths]))
    assert 1.0 - 1e-9 <= unevenness <= len(strengths) + 1e-9
    assert picking_unevenness(light_set([(0.5, strengths[0])] * len(strengths))) == pytest.approx(1.0)
