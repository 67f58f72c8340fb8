"""The energy map: per-pixel energy, and its profiles along either side of a rectangle."""

import numpy as np

from addon.core.energy import CHUNK_PIXELS, EnergyMap

from . import oracles


def test_weighted_profiles_of_a_region_many_chunks_tall_are_its_pixel_sums():
    """A probe 16384 pixels wide takes 4 rows per chunk (2^16 pixels): an 11-row region starting at
    row 1 is summed in three chunks (4, 4, then 3 rows), each of which must meet its own rows' weights."""
    height, width = 12, 16384
    assert CHUNK_PIXELS // width == 4
    radiance = np.random.default_rng(7).uniform(0.0, 10.0, (height, width, 3)).astype(np.float32)
    energy_map = EnergyMap(radiance)
    np.testing.assert_allclose(energy_map.energy, oracles.pixel_energy(radiance), rtol=1e-6)
    energy = energy_map.energy.astype(np.float64)
    x0, y0, x1, y1 = 3, 1, width, height
    row_weights = np.stack([np.ones(height), np.arange(height) + 1.0, (np.arange(height) - 5.5) ** 2])
    expected = [(energy[y0:y1, x0:x1] * row_weights[k, y0:y1, None]).sum(axis=0) for k in range(3)]
    np.testing.assert_allclose(energy_map.column_profile(x0, y0, x1, y1, row_weights), expected, rtol=1e-12)
    column_weights = np.stack([np.ones(width), np.cos(np.arange(width) / 100.0)], axis=1)
    expected = [(energy[y0:y1, x0:x1] * column_weights[None, x0:x1, k]).sum(axis=1) for k in range(2)]
    np.testing.assert_allclose(energy_map.row_profile(x0, y0, x1, y1, column_weights), np.transpose(expected),
                               rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_plain_profiles_are_float64_sums_of_the_pixels():
    """A float32 running sum over a row of 300 pixels would be off by about 1e-7 of it; the profiles
    are float64 sums (to 1e-13) of the stored float32 energies."""
    radiance = np.random.default_rng(3).uniform(0.0, 1e3, (6, 300, 3)).astype(np.float32)
    energy_map = EnergyMap(radiance)
    energy = energy_map.energy.astype(np.float64)
    region = (5, 1, 290, 6)
    rows, columns = energy_map.row_profile(*region), energy_map.column_profile(*region)
    assert rows.dtype == columns.dtype == np.float64
    np.testing.assert_allclose(rows, energy[1:6, 5:290].sum(axis=1), rtol=1e-13)
    np.testing.assert_allclose(columns, energy[1:6, 5:290].sum(axis=0), rtol=1e-13)
    assert np.isclose(energy_map.region_energy(*region), energy[1:6, 5:290].sum(), rtol=1e-13, atol=0.0)
