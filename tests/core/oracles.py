"""Independent oracles for the core, written from docs/algorithm.md, never from the code.

Everything here is plain pixel sums in float64 over small images: no summed-area tables, no
separable moments, nothing imported from addon.core. Each function names the rule it follows.
"""

import math

import numpy as np
import pytest

LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709
TIE = 1e-12  # cuts within this fraction of the energy (or energy x pi^2) of the best are ties
NOISE = 1e-12  # the float64 summed-area tables' rounding, as a fraction of the probe's energy


def polar_angles(height):
    """theta_i = pi (i + 1/2) / H, row 0 at the top."""
    return math.pi * (np.arange(height) + 0.5) / height


def azimuths(width):
    """phi_j = pi - 2 pi (j + 1/2) / W: the image centre looks along +X."""
    return math.pi - 2.0 * math.pi * (np.arange(width) + 0.5) / width


def pixel_solid_angles(height, width):
    """(H, W) array of (2 pi / W)(pi / H) sin theta_i."""
    row = (2.0 * math.pi / width) * (math.pi / height) * np.sin(polar_angles(height))
    return np.repeat(row[:, None], width, axis=1)


def direction(theta, phi):
    """Unit vector(s) of polar angle theta (from +Z) and azimuth phi (from +X toward +Y)."""
    theta, phi = np.broadcast_arrays(np.asarray(theta, np.float64), np.asarray(phi, np.float64))
    return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)


def pixel_directions(height, width):
    """(H, W, 3) unit vectors of every pixel centre."""
    return direction(polar_angles(height)[:, None], azimuths(width)[None, :])


def euler_xyz(rx, ry, rz):
    """Blender's XYZ Euler rotation R = Rz Ry Rx (degrees), multiplied out on paper (Tait-Bryan X-Y-Z)."""
    cx, sx, cy, sy, cz, sz = (f(math.radians(a)) for a in (rx, ry, rz) for f in (math.cos, math.sin))
    return np.array([[cy * cz, sx * sy * cz - cx * sz, cx * sy * cz + sx * sz],
                     [cy * sz, sx * sy * sz + cx * cz, cx * sy * sz - sx * cz],
                     [-sy, sx * cy, cx * cy]])


def pixel_energy(radiance):
    """E = Y * dw per pixel, float64."""
    height, width = radiance.shape[:2]
    return (radiance.astype(np.float64) @ LUMA) * pixel_solid_angles(height, width)


def rectangle_sum(values, region):
    x0, y0, x1, y1 = region
    return float(values[y0:y1, x0:x1].sum(dtype=np.float64))


def area(region):
    x0, y0, x1, y1 = region
    return (x1 - x0) * (y1 - y0)


# --- the median cut ---------------------------------------------------------------------------

def cuts_between_columns(region, height, width):
    """The longest side on the sphere: width (x1-x0)(2pi/W) sin(theta at the middle row), height
    (y1-y0) pi/H; width wins ties; one-pixel-wide regions are cut between rows, one-pixel-tall
    ones between columns."""
    x0, y0, x1, y1 = region
    if x1 - x0 == 1:
        return False
    if y1 - y0 == 1:
        return True
    width_radians = (x1 - x0) * (2.0 * math.pi / width) * math.sin(math.pi * (y0 + y1) / 2.0 / height)
    return width_radians >= (y1 - y0) * (math.pi / height)


def nearest_middle(candidates, length):
    """Of boundary offsets ``candidates`` (1 .. length-1), the one nearest length/2; the lower on a tie."""
    return min(candidates, key=lambda k: (abs(k - length / 2.0), k))


def boundary_imbalances(energy, region):
    """Whether the cut runs between columns, and {offset k: |2 * (energy before boundary k) - region's
    energy|} for every inner boundary k = 1 .. length-1 across the longest side."""
    height, width = energy.shape
    x0, y0, x1, y1 = region
    block = energy[y0:y1, x0:x1].astype(np.float64)
    across_columns = cuts_between_columns(region, height, width)
    prefix = np.cumsum(block.sum(axis=0) if across_columns else block.sum(axis=1))
    total = float(prefix[-1])
    return across_columns, {k: abs(2.0 * float(prefix[k - 1]) - total) for k in range(1, len(prefix))}


def halves_at(region, across_columns, offset):
    x0, y0, x1, y1 = region
    if across_columns:
        return (x0, y0, x0 + offset, y1), (x0 + offset, y0, x1, y1)
    return (x0, y0, x1, y0 + offset), (x0, y0 + offset, x1, y1)


def assert_median_split(energy, region, halves):
    """``halves`` must be the median cut of ``region``: the most even boundary across the longest
    side, ties (within TIE of the region's energy) to the one nearest the middle - up to the
    summed-area table's rounding (NOISE of the probe's energy), so that a region whose light is at
    that level (a dim corner beside a sun) is held to 'a most even cut, none clearly tied nearer
    the middle'."""
    across_columns, imbalance = boundary_imbalances(energy, region)
    offsets = [k for k in imbalance if halves_at(region, across_columns, k) == tuple(halves)]
    assert offsets, f"{region} was not cut across its longest side into {halves}"
    chosen, length = offsets[0], len(imbalance) + 1
    slack = NOISE * float(energy.sum(dtype=np.float64))
    tie = TIE * rectangle_sum(energy, region)
    least = min(imbalance.values())
    assert imbalance[chosen] <= least + tie + slack, f"{region}: {halves} is not the most even cut"
    nearer = [k for k in imbalance if abs(k - length / 2.0) < abs(chosen - length / 2.0)
              and imbalance[k] <= least + tie - slack]
    assert not nearer, f"{region}: offset {nearer[0]} ties and is nearer the middle than {chosen}"


def assert_median_cut(energy, regions, count, split):
    """``regions`` must be the median cut of ``energy`` into ``count`` regions, in order.

    Every round splits each splittable region (more than one pixel) in place, its two halves
    (left/top first) taking its place in the list. Where the round would overshoot ``count``,
    only the highest-energy regions are split (regions whose energies agree to rounding noise may
    be taken in any order). ``split(region)`` is the code's own cut, followed here so that a
    near-black region's noise-decided cut does not derail the replay; every one is checked
    with assert_median_split.
    """
    height, width = energy.shape
    slack = NOISE * float(energy.sum(dtype=np.float64))
    current = [(0, 0, width, height)]
    while len(current) < count:
        splittable = [k for k, r in enumerate(current) if area(r) > 1]
        wanted = count - len(current)
        if wanted >= len(splittable):
            chosen = set(splittable)
        else:
            found = set(regions)
            chosen = {k for k in splittable if current[k] not in found}
            assert len(chosen) == wanted, (current, regions)
            split_energies = [rectangle_sum(energy, current[k]) for k in chosen]
            whole_energies = [rectangle_sum(energy, current[k]) for k in splittable if k not in chosen]
            assert min(split_energies) >= max(whole_energies) - slack, "a brighter region was left whole"
        next_regions = []
        for k, region in enumerate(current):
            if k in chosen:
                halves = split(region)
                assert_median_split(energy, region, halves)
                next_regions.extend(halves)
            else:
                next_regions.append(region)
        current = next_regions
    assert list(regions) == current


# --- variance minimisation --------------------------------------------------------------------

def region_variance(energy, region):
    """sum E (sin^2 theta (phi - phi_c)^2 + (theta - theta_c)^2) about the best centre: theta_c the
    E-weighted mean of theta, phi_c the E sin^2 theta-weighted mean of phi; 0 for a black region."""
    height, width = energy.shape
    x0, y0, x1, y1 = region
    block = energy[y0:y1, x0:x1].astype(np.float64)
    theta = np.repeat(polar_angles(height)[y0:y1, None], x1 - x0, axis=1)
    phi = np.repeat(azimuths(width)[None, x0:x1], y1 - y0, axis=0)
    weight = block * np.sin(theta) ** 2
    if block.sum() <= 0.0:
        return 0.0
    theta_c = (block * theta).sum() / block.sum()
    phi_c = (weight * phi).sum() / weight.sum()
    return float((weight * (phi - phi_c) ** 2).sum() + (block * (theta - theta_c) ** 2).sum())


def variance_split(energy, region):
    """The cut (along either axis) with the least total variance of the halves; cuts within
    TIE * total * pi^2 of it are ties, which go to the longest side, then nearest the middle."""
    height, width = energy.shape
    x0, y0, x1, y1 = region
    floor = TIE * float(energy.sum(dtype=np.float64)) * math.pi ** 2
    columns = {k: ((x0, y0, x0 + k, y1), (x0 + k, y0, x1, y1)) for k in range(1, x1 - x0)}
    rows = {k: ((x0, y0, x1, y0 + k), (x0, y0 + k, x1, y1)) for k in range(1, y1 - y0)}
    cost = {halves: region_variance(energy, halves[0]) + region_variance(energy, halves[1])
            for halves in [*columns.values(), *rows.values()]}
    least = min(cost.values())
    axes = [(columns, x1 - x0), (rows, y1 - y0)]
    if not cuts_between_columns(region, height, width):
        axes.reverse()
    for cuts, length in axes:
        tied = [k for k, halves in cuts.items() if cost[halves] <= least + floor]
        if tied:
            return cuts[nearest_middle(tied, length)]
    raise AssertionError("no cut")


def assert_variance_cut(energy, regions, count):
    """``regions`` must be ``count`` regions made by cutting, each time, the region of largest
    variance (then largest energy) at its variance_split.

    Checked as a tree: following variance_split from the whole image down to the regions must
    reproduce them exactly, and no splittable region left whole may rank above one that was cut
    (cuts never raise variance or energy, so the greedy order is exactly that).
    """
    height, width = energy.shape
    total = float(energy.sum(dtype=np.float64))
    floor = TIE * total * math.pi ** 2
    found, cut, whole = set(regions), [], []
    pending = [(0, 0, width, height)]
    while pending:
        region = pending.pop()
        if region in found:
            whole.append(region)
            continue
        assert area(region) > 1, f"{region} is a single pixel that is not among the regions"
        cut.append(region)
        pending.extend(variance_split(energy, region))
    assert sorted(whole) == sorted(regions) and len(regions) == count

    def rank(region):
        variance = region_variance(energy, region)
        return (variance if variance > floor else 0.0), rectangle_sum(energy, region)

    for leaf in (r for r in whole if area(r) > 1):
        leaf_variance, leaf_energy = rank(leaf)
        for parent in cut:
            parent_variance, parent_energy = rank(parent)
            if leaf_variance == 0.0 and parent_variance == 0.0:
                assert leaf_energy <= parent_energy + TIE * total, (leaf, parent)
            else:
                assert leaf_variance <= parent_variance + 1e-9 * total * math.pi ** 2, (leaf, parent)


# --- regions to lights ------------------------------------------------------------------------

def region_light(radiance, region, to_world=np.eye(3), strength_scale=1.0):
    """The light of a region: rgb = sum L dw; strength = Y(rgb); colour rgb / strength (white when
    black); direction the normalised E-weighted mean of the pixel directions (the rectangle's
    centre for a black region) taken to the world by ``to_world``; solid angle sum dw; angle
    2 acos(1 - omega / 2 pi) (2 pi past a whole sphere, which the
    midpoint rule's pixels exceed on images a few rows tall); centroid the E-weighted mean of the pixel centres;
    spread the uniform cone of the same mean cosine to the light, 2 acos(2 |sum E w| / sum E - 1)
    (0 for a black region)."""
    height, width = radiance.shape[:2]
    x0, y0, x1, y1 = region
    solid = pixel_solid_angles(height, width)[y0:y1, x0:x1]
    pixels = radiance[y0:y1, x0:x1].astype(np.float64)
    energy = (pixels @ LUMA) * solid
    rgb = strength_scale * (pixels * solid[:, :, None]).sum(axis=(0, 1))
    strength = float(rgb @ LUMA)
    defined = True
    if energy.sum() > 0.0:
        summed = (energy[:, :, None] * pixel_directions(height, width)[y0:y1, x0:x1]).sum(axis=(0, 1))
        defined = np.linalg.norm(summed) > 1e-6 * energy.sum()  # a whole ring of equal light has no mean
        columns, rows = np.meshgrid(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
        centroid = ((energy * columns).sum() / energy.sum(), (energy * rows).sum() / energy.sum())
        mean_cosine = float(np.linalg.norm(summed) / energy.sum())
        spread = 2.0 * math.acos(min(1.0, max(-1.0, 2.0 * mean_cosine - 1.0)))
    else:
        centroid = ((x0 + x1) / 2.0, (y0 + y1) / 2.0)
        summed = direction(math.pi * centroid[1] / height, math.pi - 2.0 * math.pi * centroid[0] / width)
        spread = 0.0
    world = to_world @ (summed / np.linalg.norm(summed))
    omega = float(solid.sum())
    return {"direction": world / np.linalg.norm(world) if defined else None, "rgb": rgb, "strength": strength,
            "color": rgb / strength if strength > 0.0 else np.ones(3), "solid_angle": omega,
            "angle": 2.0 * math.acos(max(-1.0, 1.0 - omega / (2.0 * math.pi))), "centroid_px": centroid,
            "spread_angle": spread}


def assert_lights_match(radiance, light_set, to_world=np.eye(3), strength_scale=1.0):
    for light in light_set.lights:
        expected = region_light(radiance, light.region, to_world, strength_scale)
        scale = max(float(np.abs(expected["rgb"]).max()), 1e-300)
        np.testing.assert_allclose(light.rgb, expected["rgb"], rtol=1e-9, atol=1e-12 * scale)
        assert light.strength == pytest.approx(expected["strength"], rel=1e-9, abs=1e-12 * scale)
        np.testing.assert_allclose(light.color, expected["color"], rtol=1e-6, atol=1e-9)
        if expected["direction"] is not None:
            np.testing.assert_allclose(light.direction, expected["direction"], atol=1e-7)
        np.testing.assert_allclose(light.centroid_px, expected["centroid_px"], atol=1e-6)
        assert math.isclose(light.solid_angle, expected["solid_angle"], rel_tol=1e-12)
        assert math.isclose(light.angle, expected["angle"], rel_tol=1e-9)
        assert light.spread_angle == pytest.approx(expected["spread_angle"], rel=1e-6, abs=1e-6)

