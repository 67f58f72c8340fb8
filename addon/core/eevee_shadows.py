"""How many suns EEVEE can shadow, and at what resolution: the shadow budget of a constellation.

EEVEE draws every sun's shadow into pages of one shared pool (4 pages per MB; 512 MB by
default, at most 1024 in Blender 4.2). A sun's pages cover the view with clipmap levels whose
texel grows with the distance to the camera, so their number hardly depends on the render's
resolution or the scene's size, and falls about fourfold for each 0.2 taken off the scene's
shadow resolution scale (EEVEE turns it into a level bias). When the pool is full, EEVEE
drops pages at random: suns lose their shadows in patches and light leaks into shadowed
places ("Shadow buffer full").

PAGES_PER_SUN holds the pages one sun needed per frame, measured from EEVEE's own "(needed /
available)" count on the course scene (16 suns at 300x166 and 60x33; the same within 10 % with
the camera looking at the horizon and a 1 km clip), with a 30 % margin for other views. A
constellation gets the highest resolution scale at which all its suns fit in the pool; where
none fits the default pool, the pool is raised to MAX_POOL_MB; where even the lowest scale does
not fit that, only the brightest suns that fit cast shadows (the others carry the least light;
of equally bright suns, the earlier ones).
"""

from dataclasses import dataclass

import numpy as np

PAGES_PER_MB = 4
DEFAULT_POOL_MB = 512  # EEVEE's default
MAX_POOL_MB = 1024  # the largest pool in every supported Blender (4.2 stops there; larger ones can fail to allocate)
POOL_SIZES_MB = (16, 32, 64, 128, 256, 512, 1024)
# (shadow resolution scale, pages one sun needs): measured 10.4, 11.4, 13, 17, 23, 34, 53, 224 pages, plus 30 %
PAGES_PER_SUN = ((0.2, 13.5), (0.25, 14.8), (0.3, 17.0), (0.4, 22.0), (0.5, 30.0), (0.6, 44.0), (0.7, 69.0),
                 (1.0, 291.0))
MIN_SCALE = PAGES_PER_SUN[0][0]
SHARP_SCALE = 0.5  # below this the pool is raised first (while it can be)
SCALE_STEP = 0.05


@dataclass(frozen=True)
class ShadowBudget:
    pool_mb: int  # the scene's shadow pool size
    resolution_scale: float  # the scene's shadow resolution scale
    shadowed: tuple  # one bool per sun: whether it casts a shadow

    @property
    def pages(self):
        """The pages the shadowed suns are expected to need."""
        return sum(self.shadowed) * pages_per_sun(self.resolution_scale)


def pages_per_sun(scale):
    """Pages one sun is expected to need at a shadow resolution ``scale`` (log-linear between measurements)."""
    scales, pages = zip(*PAGES_PER_SUN)
    return float(np.exp(np.interp(scale, scales, np.log(pages))))


def shadow_budget(energies, pool_mb=DEFAULT_POOL_MB, resolution_scale=1.0):
    """The ShadowBudget for suns of ``energies`` in a scene whose pool and scale are now ``pool_mb``
    and ``resolution_scale``: never a larger scale than the scene's own, never a smaller pool; the
    smallest pool that fits at SHARP_SCALE or above, since the pool is memory on the GPU."""
    count = len(energies)
    pools = [pool_mb] + [size for size in POOL_SIZES_MB if pool_mb < size <= MAX_POOL_MB]
    top = min(resolution_scale, 1.0)
    steps = np.round(np.arange(1.0, MIN_SCALE - 1e-9, -SCALE_STEP), 2)
    scales = [float(top)] + [float(step) for step in steps if step < top]
    for pool in pools:
        last_pool = pool == pools[-1]
        for scale in scales:
            if scale < top and scale < SHARP_SCALE and not last_pool:
                break  # a larger pool keeps the shadows sharper
            if count * pages_per_sun(scale) <= pool * PAGES_PER_MB:
                return ShadowBudget(pool, scale, (True,) * count)
    pool, scale = pools[-1], scales[-1]
    fitting = int(pool * PAGES_PER_MB // pages_per_sun(scale))
    brightest = set(np.argsort(-np.asarray(energies, np.float64), kind="stable")[:fitting].tolist())
    return ShadowBudget(pool, scale, tuple(index in brightest for index in range(count)))
