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

A baked sky's sun holds most of the energy (75 % for a Sky Texture with its sun at 20 degrees),
and the median cut can split it only into the few pixels it was put in: picked too rarely, its
light comes in rare huge samples. The second moment of uniform picks relative to the squared mean,
N sum(s^2) / sum(s)^2 of the strengths s, is 1 for equal suns and N when one holds all: 3.9 for that
sky in 16 median-cut lamps, 15 in 64 and 61 in 256; there the per-pixel L1 against the world was
72 % without the tree and 12 % with it (64 lamps, benchmarks/any_world.py, 16 samples, 80 x 60).
Uniform picks multiply the variance by about that moment, the tree picks by energy but costs per
sample 2.2 times the tree-less time at 16 suns, 7.7 at 64 and 27 at 256 (the table in
measurements.md), about N / 8: so the tree is also kept where the moment passes max(2, N / 8).
Of Blender's bundled HDRIs in 16, 64 or 256 lights, no median cut passes it (forest and sunset,
where the tree-less renders won, stay near 1); of the variance cuts city, studio and sunrise in 16
lights and sunrise in 64 and 256 do.
"""

import numpy as np

MAX_HIDDEN_SHARE = 0.5  # of the energy below the horizon, for the tree to be left off
MIN_UNEVENNESS_LIMIT = 2.0  # picking_unevenness above which the tree is kept is max(this, N / 8)


def below_horizon_share(light_set):
    """The share of the constellation's energy (luminance) that comes from below the world's horizon."""
    strengths = np.array([light.strength for light in light_set.lights], np.float64)
    below = np.array([light.direction[2] < 0.0 for light in light_set.lights])
    total = strengths.sum()
    return float(strengths[below].sum() / total) if total > 0.0 else 0.0


def picking_unevenness(light_set):
    """N sum(s^2) / sum(s)^2 of the lights' strengths s: 1 when all are equal, N when one holds all."""
    strengths = np.array([light.strength for light in light_set.lights], np.float64)
    total = strengths.sum()
    return float(len(strengths) * np.sum(strengths ** 2) / total ** 2) if total > 0.0 else 1.0


def light_tree_pays(light_set, world_lights):
    """Whether the light tree should be on for ``light_set``; ``world_lights``: the world still
    lights something (reflections) beside the lamps."""
    return (world_lights or below_horizon_share(light_set) > MAX_HIDDEN_SHARE
            or picking_unevenness(light_set) > max(MIN_UNEVENNESS_LIMIT, len(light_set.lights) / 8.0))
