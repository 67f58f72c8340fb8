"""The EEVEE shadow budget: every shadowed sun's pages fit the pool, without shrinking the user's settings."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.eevee_shadows import MAX_POOL_MB, PAGES_PER_MB, PAGES_PER_SUN, pages_per_sun, shadow_budget


def test_pages_per_sun_pass_through_the_measurements_and_fall_with_the_scale():
    for scale, pages in PAGES_PER_SUN:
        assert pages_per_sun(scale) == pytest.approx(pages)
    # between two measurements the count is their geometric mean at the midpoint (log-linear)
    assert pages_per_sun(0.55) == pytest.approx(np.sqrt(30.0 * 44.0))
    scales = np.linspace(0.2, 1.0, 50)
    assert all(np.diff([pages_per_sun(s) for s in scales]) > 0)


@pytest.mark.parametrize("count, pool, scale", [
    (4, 512, 1.0),  # 4 x 291 pages fit the default 2048
    (16, 512, 0.8),  # 16 x 291 do not; at 0.8: 16 x 110.8 = 1773 (between 0.7's 69 and 1.0's 291)
    (64, 512, 0.5),  # 64 x 30 = 1920 <= 2048
    (128, 1024, 0.5),  # 128 x 30 = 3840: only the 4096 pages of the largest pool hold them
])
def test_the_highest_scale_that_fits_in_the_smallest_pool(count, pool, scale):
    budget = shadow_budget([1.0] * count)
    assert (budget.pool_mb, budget.resolution_scale) == (pool, scale)
    assert all(budget.shadowed)
    assert count * pages_per_sun(scale) <= pool * PAGES_PER_MB


def test_256_suns_fit_the_largest_pool_at_a_quarter_of_the_resolution():
    budget = shadow_budget([1.0] * 256)
    assert (budget.pool_mb, budget.resolution_scale) == (MAX_POOL_MB, 0.25) and all(budget.shadowed)
    assert 256 * 14.8 <= MAX_POOL_MB * PAGES_PER_MB < 256 * 17.0  # 0.3 would need 17 pages a sun


def test_beyond_the_largest_pool_only_the_brightest_suns_cast_shadows():
    energies = np.linspace(1.0, 2.0, 400)[::-1]  # brightest first
    budget = shadow_budget(energies)
    assert budget.pool_mb == MAX_POOL_MB and budget.resolution_scale == 0.2
    fitting = int(MAX_POOL_MB * PAGES_PER_MB // 13.5)  # 13.5 pages a sun at the lowest scale: 303 suns
    assert budget.shadowed == tuple([True] * fitting + [False] * (400 - fitting))
    assert budget.pages <= MAX_POOL_MB * PAGES_PER_MB


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=600), st.sampled_from([64, 256, 512, 1024, 2048]),
       st.floats(0.1, 2.0))
def test_the_budget_never_overflows_and_never_takes_from_the_user(energies, pool, scale):
    budget = shadow_budget(energies, pool, scale)
    assert budget.pool_mb >= pool and budget.resolution_scale <= max(scale, 0.2) + 1e-9
    assert len(budget.shadowed) == len(energies)
    assert budget.pages <= max(budget.pool_mb, pool) * PAGES_PER_MB
    lit = [e for e, on in zip(energies, budget.shadowed) if on]
    dark = [e for e, on in zip(energies, budget.shadowed) if not on]
    assert not lit or not dark or min(lit) >= max(dark)  # shadows go to the brightest suns


def test_a_scale_above_one_is_taken_as_one():
    # Blender's shadow resolution scale stops at 1.0, where the measurements stop too
    budget = shadow_budget([1.0] * 4, 512, 1.5)
    assert (budget.pool_mb, budget.resolution_scale) == (512, 1.0) and all(budget.shadowed)


def test_a_scene_already_below_the_sharp_scale_keeps_its_pool_where_its_suns_fit():
    # 4 suns at 0.3: 4 x 17 = 68 pages, far below the 2048 of 512 MB; no reason to raise the pool
    budget = shadow_budget([1.0] * 4, 512, 0.3)
    assert (budget.pool_mb, budget.resolution_scale) == (512, 0.3) and all(budget.shadowed)


def test_suns_that_exactly_fill_the_pool_fit():
    # 4 suns x 17 pages at 0.3 = 68 pages = 17 MB x 4 pages per MB: full, not over
    budget = shadow_budget([1.0] * 4, 17, 0.3)
    assert (budget.pool_mb, budget.resolution_scale) == (17, 0.3) and all(budget.shadowed)


@pytest.mark.parametrize("pool", [64, 2048])
def test_beyond_any_pool_the_largest_one_is_used_at_the_lowest_scale(pool):
    # 1000 suns x 13.5 pages = 13500 pages: more than 1024 MB (4096 pages) or 2048 MB (8192) hold.
    # From 64 MB the pool goes up to 1024 MB: 4096 // 13.5 = 303 suns; a 2048 MB pool stays: 8192 // 13.5 = 606.
    budget = shadow_budget(np.linspace(2.0, 1.0, 1000), pool)
    largest = max(pool, MAX_POOL_MB)
    fitting = {MAX_POOL_MB: 303, 2048: 606}[largest]
    assert (budget.pool_mb, budget.resolution_scale) == (largest, 0.2)
    assert budget.shadowed == tuple([True] * fitting + [False] * (1000 - fitting))


def test_among_equally_bright_suns_the_earlier_ones_cast_the_shadows():
    # 400 suns alternately of energy 1 and 2: 303 fit at 1024 MB, 0.2; all 200 of energy 2, then
    # the first 103 of energy 1 (indices 0, 2, .., 204)
    budget = shadow_budget([1.0, 2.0] * 200)
    expected = tuple(index % 2 == 1 or index <= 204 for index in range(400))
    assert budget.shadowed == expected and sum(expected) == 303


def test_unsigned_integer_energies_rank_by_value():
    # -energies of an unsigned array would wrap round (-x -> 2^32 - x) and rank a black sun (-0 = 0)
    # as the brightest; 303 of the 400 fit: the suns of energy 97 .. 399
    energies = np.arange(400, dtype=np.uint32)
    budget = shadow_budget(energies)
    assert budget.shadowed == tuple([False] * 97 + [True] * 303)
