"""Few lights that count: N suns whose directions and energies are fitted to the probe's irradiance.

The cuts give every light a region and put it at the region's centroid; with few lights a region
is a large piece of sky and its centroid a poor stand-in. Here the lights are chosen to minimise
the irradiance error itself (irradiance.py): the squared difference between the lights' cosine
lobes and the probe's irradiance over an even spread of normals, a different set from the 1000
the error is scored on, so the score is not the fitting set.

The probe is summarised on the irradiance error's own coarse grid (at most 128 x 64 cells): per
cell its rgb energy (sum L dw) and, per channel, sum L dw w, in one float64 sweep that also fills
the error's CoarseCells. Two kinds of start are fitted and the best kept:

- the variance cut's lights (its region centroids and energies), so that with many lights the
  fit is never worse than the variance cut it starts from;
- energy-weighted spherical k-means of the cells (k-means++ seeding with a fixed seed, then Lloyd
  steps), which with few lights lands on the sky's bright lobes rather than on a cut's tiling;
- up to FULL_STEP_LIGHTS lights, an even spread (a Fibonacci spiral of the lights, turned by fixed
  turns): the best few lights may sit where the probe has little light, such as one under the
  horizon that fills the sky's shadow side, which no start drawn from the light reaches (rnl, 4
  lights: 7.98 % against 8.28 % from the others).

From each start, Levenberg-Marquardt steps move the directions (two tangent angles each) and the
luminance energies together, energies kept non-negative; a light whose energy falls to 0 is moved
to the normal where the lights fall shortest of the probe and the steps go on. At the end each
channel's energies are solved by non-negative least squares under that channel's total, so the
lights' rgb sums to the probe's exactly and every colour is non-negative.

Each light stands for the cells nearest to it (the largest cosine between the cell's mean
direction and the light's): its ``region`` is their bounding pixel rectangle, its solid angle
theirs, and its ``spread_angle`` the cone of the same energy-weighted mean cosine of their light
to its direction (lights.py). Energies are what the fit gives, not the cells' energy: the fit
gives up equal (or region-true) energy per light to follow the irradiance (docs/algorithm.md).
"""

from dataclasses import dataclass

import numpy as np

from .color import luminance
from .irradiance import CHUNK_PIXELS, GRID_HEIGHT, GRID_WIDTH, cell_irradiance, fibonacci_normals
from .lights import make_light, region_lights, scaled_light_rgb
from .parallel import in_threads
from .sphere import (column_azimuths, direction_to_pixel, euler_xyz_matrix, mean_cosine_cone_angle, pixel_direction,
                     row_polar_angles, row_solid_angles)

FIT_NORMAL_COUNT = 1500
NORMALS_PER_LIGHT = 24  # at least this many fitting normals per light: fewer let many lights fit between them
FIT_NORMAL_TURN = euler_xyz_matrix((31.0, 17.0, 53.0))  # turns the fitting spiral off the scoring one
MAX_FIT_LIGHTS = 64  # for time: 256 lights took 74 s on a 256 x 128 probe (0.015 % against variance's 0.037 %)
KMEANS_SEED = 2024
KMEANS_STARTS = 32  # k-means starts times lights: several starts where a fit is cheap, one from 32 lights on
SPREAD_STARTS = 32  # even-spread starts times lights (at most MAX_SPREAD_STARTS), up to FULL_STEP_LIGHTS lights
MAX_SPREAD_STARTS = 8
SPREAD_SEED = 1
LLOYD_STEPS = 12
FIT_STEPS = 80
RESEED_ROUNDS = 3
FULL_STEP_LIGHTS = 16
STEP_GAIN = 1e-5  # the steps stop when one gains less than this share of the cost


@dataclass
class CellSummary:
    """The probe on a coarse grid: per cell rgb energy, per-channel direction sums, solid angle, pixel bounds."""
    rgb: np.ndarray  # (cells, 3): sum L dw
    channel_vectors: np.ndarray  # (cells, 3 channels, 3): sum L dw w
    solid_angle: np.ndarray  # (cells,)
    bounds: np.ndarray  # (cells, 4): x0, y0, x1, y1, half-open, y from the top
    grid_shape: tuple  # (bands, columns) of cells, row-major

    @property
    def luminance_vectors(self):
        return luminance(np.swapaxes(self.channel_vectors, 1, 2))


def cell_summary(radiance, grid_width=GRID_WIDTH, grid_height=GRID_HEIGHT, irradiance_cells=None):
    """CellSummary of validated radiance, in one threaded float64 sweep whose luminance rows also go
    to ``irradiance_cells`` (irradiance.CoarseCells) when given."""
    height, width = radiance.shape[:2]
    row_edges = np.linspace(0, height, min(grid_height, height) + 1).round().astype(np.int64)
    column_edges = np.linspace(0, width, min(grid_width, width) + 1).round().astype(np.int64)
    theta, phi = row_polar_angles(height), column_azimuths(width)
    solid_angle = row_solid_angles(height, width)
    row_factors = np.stack([solid_angle, solid_angle * np.sin(theta), solid_angle * np.cos(theta)])
    rows_per_chunk = max(1, CHUNK_PIXELS // width)
    chunks = [(band, start, min(start + rows_per_chunk, row_edges[band + 1]))
              for band in range(len(row_edges) - 1)
              for start in range(row_edges[band], row_edges[band + 1], rows_per_chunk)]

    def chunk_sums(chunk):
        band, start, stop = chunk
        block = radiance[start:stop].astype(np.float64)
        if irradiance_cells is not None:
            irradiance_cells.add(start, luminance(block))
        return np.tensordot(row_factors[:, start:stop], block, axes=(1, 0))  # 3 factors x W x 3 channels

    columns = np.zeros((len(row_edges) - 1, 3, width, 3))
    for (band, _, _), sums in zip(chunks, in_threads(chunk_sums, chunks)):
        columns[band] += sums
    energy, ring, axial = columns[:, 0], columns[:, 1], columns[:, 2]  # bands x W x channels
    vectors = np.stack([ring * np.cos(phi)[:, None], ring * np.sin(phi)[:, None], axial], axis=-1)
    starts = column_edges[:-1]
    rgb = np.add.reduceat(energy, starts, axis=1).reshape(-1, 3)
    channel_vectors = np.add.reduceat(vectors, starts, axis=1).reshape(-1, 3, 3)
    band_solid = np.add.reduceat(solid_angle, row_edges[:-1])
    cell_solid = (band_solid[:, None] * np.diff(column_edges)[None, :]).reshape(-1)
    y0, x0 = np.meshgrid(row_edges[:-1], column_edges[:-1], indexing="ij")
    y1, x1 = np.meshgrid(row_edges[1:], column_edges[1:], indexing="ij")
    bounds = np.stack([x0.ravel(), y0.ravel(), x1.ravel(), y1.ravel()], axis=1)
    return CellSummary(rgb, channel_vectors, cell_solid, bounds, (len(row_edges) - 1, len(column_edges) - 1))


def target_vectors(summary, count):
    """The per-channel cell vectors the fit's targets for ``count`` lights are summed from: up to
    FULL_STEP_LIGHTS lights, 2 x 2 cells merged into one where the grid allows, which costs a quarter
    of the time and moves the targets by 2-5e-4 of their mean (measured on noon_grass, rnl and
    interior), a tenth of the error of 16 fitted lights; beyond, the cells themselves, since 64
    lights come within that of the probe (studio, turned: 0.07 %)."""
    bands, columns = summary.grid_shape
    vectors = summary.channel_vectors.reshape(bands, columns, 3, 3)
    if count <= FULL_STEP_LIGHTS and bands % 2 == 0 and columns % 2 == 0:
        vectors = vectors.reshape(bands // 2, 2, columns // 2, 2, 3, 3).sum(axis=(1, 3))
    return vectors.reshape(-1, 3, 3)


def fit_normals(count):
    """The normals ``count`` lights are fitted on: a Fibonacci spiral of FIT_NORMAL_COUNT, or NORMALS_PER_LIGHT
    per light where that is more, turned off the scoring one."""
    return fibonacci_normals(max(FIT_NORMAL_COUNT, NORMALS_PER_LIGHT * count)) @ FIT_NORMAL_TURN.T


def least_squares_on_simplex(gram, rhs, total):
    """argmin 1/2 x'Gx - h'x over x >= 0 with sum x = ``total`` > 0: a primal active-set method (as
    Lawson & Hanson's, with the sum as an equality kept in every step's KKT system), from the best
    single variable. Each step solves the free variables' equality-constrained least squares; a
    variable leaves where the step would make it negative, and the one whose multiplier most wants
    to grow joins when the free ones are optimal."""
    size = len(rhs)
    first = int(np.argmin(0.5 * total * total * np.diag(gram) - total * rhs))
    x = np.zeros(size)
    x[first] = total
    free = np.zeros(size, bool)
    free[first] = True
    tolerance = 1e-12 * (np.abs(rhs).max() + np.abs(gram).max() * total)
    for _ in range(4 * size + 4):
        index = np.flatnonzero(free)
        kkt = np.zeros((len(index) + 1, len(index) + 1))
        kkt[:-1, :-1] = gram[np.ix_(index, index)]
        kkt[:-1, -1] = kkt[-1, :-1] = 1.0
        solution = np.linalg.lstsq(kkt, np.append(rhs[index], total), rcond=None)[0]
        trial, multiplier = np.zeros(size), solution[-1]
        trial[index] = solution[:-1]
        if np.all(trial[index] > 0.0):
            x = trial
            growth = rhs - gram @ x - multiplier  # how much each variable at 0 would lower the cost
            growth[free] = -np.inf
            joining = int(np.argmax(growth))
            if growth[joining] <= tolerance:
                break
            free[joining] = True
            continue
        falling = index[trial[index] <= 0.0]
        ratios = x[falling] / (x[falling] - trial[falling])  # x > 0 >= trial there
        step = int(np.argmin(ratios))
        x = x + ratios[step] * (trial - x)
        x[falling[step]] = 0.0  # the one that reaches 0 first leaves, exactly
        free &= x > 0.0
        x[~free] = 0.0
    return x


def energies_under_total(lobes, target, total):
    """Non-negative energies of the (normals x lights) cosine ``lobes`` nearest ``target`` whose sum is
    exactly ``total`` (scaled onto it at the end, a change of a few ulps)."""
    if total <= 0.0:
        return np.zeros(lobes.shape[1])
    scale = total / lobes.shape[1]  # energies of about 1
    gram = np.einsum("ma,mb->ab", lobes, lobes)  # not BLAS, as in _step_solver
    energies = least_squares_on_simplex(gram, lobes.T @ (target / scale), lobes.shape[1])
    return energies * (total / energies.sum())


def _lobes(normals, directions):
    return np.maximum(normals @ directions.T, 0.0)


def _tangents(directions):
    """Two unit tangents at each direction, orthogonal to it and to each other."""
    helper = np.where(np.abs(directions[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = np.cross(directions, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    return first, np.cross(directions, first)


def _residual(normals, directions, energies, target):
    return _lobes(normals, directions) @ energies - target


def _step_solver(jacobian, residual, count):
    """damping -> the Levenberg-Marquardt step (energies, first turns, second turns) for one Jacobian:
    on the whole normal matrix up to FULL_STEP_LIGHTS lights, else on each light's own 3 x 3 block
    (the lights' coupling left out), which keeps many lights' steps as cheap as a few lights'."""
    if count <= FULL_STEP_LIGHTS:
        # einsum, not BLAS: on a busy machine BLAS's threads spin, and this product took 20 ms instead of 1
        normal_matrix = np.einsum("ma,mb->ab", jacobian, jacobian)
        gradient = jacobian.T @ residual
        diagonal = np.diag(normal_matrix) + 1e-12 * np.trace(normal_matrix) / len(normal_matrix)
        return lambda damping: -np.linalg.solve(normal_matrix + damping * np.diag(diagonal), gradient)
    columns = jacobian.reshape(len(jacobian), 3, count)
    blocks = np.einsum("mai,mbi->iab", columns, columns)  # lights x 3 x 3
    gradient = np.einsum("mai,m->ia", columns, residual)
    diagonal = np.einsum("iaa->ia", blocks) + 1e-12 * np.einsum("iaa->i", blocks)[:, None]
    eye = np.eye(3)

    def step(damping):
        block_step = -np.linalg.solve(blocks + damping * diagonal[:, :, None] * eye, gradient[:, :, None])[..., 0]
        return block_step.T.reshape(-1)
    return step


def refine(normals, target, total, directions):
    """Levenberg-Marquardt on the lights' directions and luminance energies against ``target`` (the
    probe's luminance irradiance at ``normals``), from ``directions``; (directions, energies, cost)."""
    count = len(directions)
    energies = energies_under_total(_lobes(normals, directions), target, total)
    cost = float(np.sum(_residual(normals, directions, energies, target) ** 2))
    damping = 1e-3
    for round_ in range(RESEED_ROUNDS + 1):
        for _ in range(FIT_STEPS):
            first, second = _tangents(directions)
            facing = normals @ directions.T
            lit = facing > 0.0
            jacobian = np.hstack([np.where(lit, facing, 0.0), lit * energies * (normals @ first.T),
                                  lit * energies * (normals @ second.T)])
            residual = _residual(normals, directions, energies, target)
            solve_step = _step_solver(jacobian, residual, count)
            improved = False
            while damping < 1e8:
                step = solve_step(damping)
                turn = np.clip(step[count:2 * count], -0.5, 0.5)[:, None] * first \
                    + np.clip(step[2 * count:], -0.5, 0.5)[:, None] * second
                trial_directions = directions + turn
                trial_directions /= np.linalg.norm(trial_directions, axis=1, keepdims=True)
                trial_energies = np.maximum(energies + step[:count], 0.0)
                trial_cost = float(np.sum(_residual(normals, trial_directions, trial_energies, target) ** 2))
                if trial_cost < cost:
                    improved = cost - trial_cost > STEP_GAIN * cost
                    directions, energies, cost = trial_directions, trial_energies, trial_cost
                    damping = max(damping / 3.0, 1e-9)
                    break
                damping *= 4.0
            if not improved:
                break
        energies = energies_under_total(_lobes(normals, directions), target, total)
        cost = float(np.sum(_residual(normals, directions, energies, target) ** 2))
        dead = np.flatnonzero(energies <= 0.0)
        if len(dead) == 0 or round_ == RESEED_ROUNDS:
            break
        shortfall = target - _lobes(normals, directions) @ energies
        directions = directions.copy()
        directions[dead] = normals[np.argsort(shortfall)[::-1][:len(dead)]]
        damping = 1e-3
    return directions, energies, cost


def kmeans_directions(unit_directions, weights, count, seed=KMEANS_SEED):
    """``count`` directions of energy-weighted spherical k-means (k-means++ seeding, Lloyd steps)."""
    rng = np.random.default_rng(seed)
    centres = [unit_directions[rng.choice(len(weights), p=weights / weights.sum())]]
    distance = 1.0 - unit_directions @ centres[0]
    for _ in range(count - 1):
        chance = weights * np.maximum(distance, 0.0)
        if chance.sum() <= 0.0:
            chance = np.ones(len(weights))
        centres.append(unit_directions[rng.choice(len(weights), p=chance / chance.sum())])
        distance = np.minimum(distance, 1.0 - unit_directions @ centres[-1])
    centres = np.array(centres)
    weighted = unit_directions * weights[:, None]
    for _ in range(LLOYD_STEPS):
        nearest = np.argmax(unit_directions @ centres.T, axis=1)
        sums = np.stack([np.bincount(nearest, weighted[:, axis], minlength=count) for axis in range(3)], axis=1)
        lengths = np.linalg.norm(sums, axis=1)
        held = lengths > 0.0
        centres[held] = sums[held] / lengths[held, None]
    return centres


@dataclass
class Fit:
    directions: np.ndarray  # (lights, 3) unit, image frame
    rgb: np.ndarray  # (lights, 3) energies per channel, strength 1


def fit_to_cells(summary, count, start_directions, extra_starts=()):
    """The Fit of ``count`` lights to the CellSummary's irradiance, from the best of the given start
    directions (the variance cut's), energy-weighted spherical k-means, even spreads and any
    ``extra_starts`` ((count, 3) unit directions each; benchmarks/few_lights_bound.py gives random ones)."""
    normals = fit_normals(count)
    merged = target_vectors(summary, count)
    rgb_target = np.stack([cell_irradiance(merged[:, k], normals) for k in range(3)], axis=1)
    luminance_target = luminance(rgb_target)  # differs from the luminance cells' only in cells
    # whose channels straddle a normal's horizon differently
    totals = summary.rgb.sum(axis=0)
    scale = luminance_target.mean()  # the fit is made on the irradiance relative to its mean
    starts = {"variance": np.asarray(start_directions, np.float64)}
    if scale <= 0.0:  # a black probe: black lights where the cut put them
        return Fit(starts["variance"], np.zeros((count, 3)))
    vectors = summary.luminance_vectors
    lengths = np.linalg.norm(vectors, axis=1)
    lit = lengths > 0.0
    if np.count_nonzero(lit) >= count:
        for seed in range(KMEANS_SEED, KMEANS_SEED + max(1, KMEANS_STARTS // count)):
            starts[f"k-means {seed}"] = kmeans_directions(vectors[lit] / lengths[lit, None], lengths[lit], count,
                                                          seed)
    if count <= FULL_STEP_LIGHTS:
        spreads = min(MAX_SPREAD_STARTS, SPREAD_STARTS // count)
        turns = np.random.default_rng(SPREAD_SEED).uniform(0.0, 360.0, (spreads, 3))
        for index, turn in enumerate(turns):
            starts[f"spread {index}"] = fibonacci_normals(count) @ euler_xyz_matrix(turn).T
    for index, directions in enumerate(extra_starts):
        starts[f"extra {index}"] = np.asarray(directions, np.float64)
    fitted = {name: refine(normals, luminance_target / scale, float(luminance(totals)) / scale, start)
              for name, start in starts.items()}
    best = min(fitted, key=lambda name: fitted[name][2])
    directions = fitted[best][0]
    lobes = _lobes(normals, directions)
    rgb = np.stack([energies_under_total(lobes, rgb_target[:, k], float(totals[k])) for k in range(3)], axis=1)
    return Fit(directions, rgb)


def fitted_lights(radiance, count, start_regions, lookup_matrix=None, strength_scale=1.0, irradiance_cells=None):
    """``count`` Lights fitted to the irradiance of validated ``radiance``, starting from the variance cut's
    ``start_regions``; ``lookup_matrix``, ``strength_scale`` and ``irradiance_cells`` as in region_lights."""
    height, width = radiance.shape[:2]
    summary = cell_summary(radiance, irradiance_cells=irradiance_cells)
    starts = np.array([light.direction for light in region_lights(radiance, start_regions)])  # image frame
    fit = fit_to_cells(summary, count, starts)
    to_world = np.linalg.inv(lookup_matrix) if lookup_matrix is not None else np.eye(3)
    rgb = scaled_light_rgb(list(fit.rgb), strength_scale)
    return [make_light(to_world @ direction, light_rgb, *covered)
            for direction, light_rgb, covered in zip(fit.directions, rgb, _coverage(summary, fit.directions,
                                                                                     width, height))]


def _coverage(summary, directions, width, height):
    """(solid angle, region, centroid, spread angle) of each light from the cells nearest to it."""
    vectors = summary.luminance_vectors
    lengths = np.linalg.norm(vectors, axis=1)
    x0, y0, x1, y1 = summary.bounds.T
    centres = pixel_direction((x0 + x1) / 2.0, (y0 + y1) / 2.0, width, height)
    cell_directions = np.where(lengths[:, None] > 0.0, vectors / np.maximum(lengths, 1e-300)[:, None], centres)
    nearest = np.argmax(cell_directions @ directions.T, axis=1)
    energy = luminance(summary.rgb)
    covered = []
    for light, direction in enumerate(directions):
        cells = np.flatnonzero(nearest == light)
        if len(cells) == 0:
            cells = [int(np.argmax(centres @ direction))]
        region = (x0[cells].min(), y0[cells].min(), x1[cells].max(), y1[cells].max())
        cell_energy = energy[cells].sum()
        mean_cosine = float(direction @ vectors[cells].sum(axis=0) / cell_energy) if cell_energy > 0.0 else 1.0
        spread = float(mean_cosine_cone_angle(mean_cosine))
        centroid = direction_to_pixel(direction, width, height)
        covered.append((float(summary.solid_angle[cells].sum()), region, centroid, spread))
    return covered
