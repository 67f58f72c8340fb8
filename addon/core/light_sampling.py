"""Whether Cycles' light tree pays for a constellation, from where its light comes from.

Without the tree, Cycles picks every light as often. That suits the median cut's suns of about
equal energy and costs nothing per sun (1.2 times the time per sample for 256 suns as for 16,
against 14 times with the tree), but a shading point then also spends samples on suns below its
horizon, which the tree culls. Ground facing up cannot see the suns below the world's horizon,
so their share of the energy is the share of its samples wasted: 9 % for forest.exr and 20 % for
sunset.exr at N = 64, where the tree-less renders won per second of rendering, and 80 % for Grace
Cathedral (pbrt's map, lit from below in Blender's frame), where they were 7 times noisier. A world
that still lights reflections is a light of its own that gets one pick in N + 1 without the
tree: there the tree is kept.
"""

import numpy as np

MAX_HIDDEN_SHARE = 0.5  # of the energy below the horizon, for the tree to be left off


def below_horizon_share(light_set):
    """The share of the constellation's energy (luminance) that comes from below the world's horizon."""
    strengths = np.array([light.strength for light in light_set.lights], np.float64)
    below = np.array([light.direction[2] < 0.0 for light in light_set.lights])
    total = strengths.sum()
    return float(strengths[below].sum() / total) if total > 0.0 else 0.0


def light_tree_pays(light_set, world_lights):
    """Whether the light tree should be on for ``light_set``; ``world_lights``: the world still
    lights something (reflections) beside the lamps."""
    return world_lights or below_horizon_share(light_set) > MAX_HIDDEN_SHARE
