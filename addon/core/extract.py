"""The one entry point from radiance pixels to a light set, and the one table of its methods."""

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .energy import EnergyMap
from .fit_lights import MAX_FIT_LIGHTS, fitted_lights
from .horizon import horizon_halves, horizon_is_a_row, share_counts
from .lights import LightSet, region_lights
from .median_cut import median_cut_regions
from .probe import ProbeError
from .sphere import euler_xyz_matrix
from .variance_cut import variance_cut_regions


@dataclass(frozen=True)
class Method:
    """A way of turning the probe into lights, as every interface names and shows it: a cut into one
    region per light, whose lights are the regions' (lights.region_lights), or, where ``fitted``, whose
    lights are only the start of a fit to the probe's irradiance (fit_lights.fitted_lights)."""
    label: str
    description: str
    regions: Callable  # (EnergyMap, count[, bounds]) -> [(x0, y0, x1, y1)]
    fitted: bool = False


METHODS = {
    "median-cut": Method("Median Cut", "Debevec 2006: every cut halves a region's energy", median_cut_regions),
    "variance": Method("Variance", "Viriyothai & Debevec 2009: every cut minimises the halves' energy-weighted "
                                   "spread; usually a lower irradiance error, about 2-3x slower",
                       variance_cut_regions),
    "fit": Method("Fit", "Directions and energies fitted to the world's irradiance, from the variance cut and "
                         "spherical k-means: the lowest irradiance error for few lights (1 to 16); energies are "
                         f"no longer equal; at most {MAX_FIT_LIGHTS} lights, no horizon split",
                  variance_cut_regions, fitted=True),
}


def extract_lights(radiance, count, method="median-cut", rotation_euler_deg=(0.0, 0.0, 0.0),
                   lookup_matrix=None, strength_scale=1.0, horizon_split=False, irradiance_cells=None,
                   energy_map=None):
    """Split validated radiance (H x W x 3 float32, row 0 at the top) into ``count`` lights.

    The probe is seen through a Mapping node rotation (``rotation_euler_deg``, Blender XYZ
    Euler in degrees) or, for anything more general, an explicit ``lookup_matrix`` taking
    world directions to image directions; ``strength_scale`` is the Background strength.
    ``horizon_split`` cuts along the world's horizon first (see horizon.py); it needs a
    lookup that keeps the up axis (check with horizon_is_a_row) and at least two lights.
    ``irradiance_cells`` (irradiance.CoarseCells) is filled from the same sweep as the lights.
    ``energy_map`` is the radiance's EnergyMap where the caller keeps one; by default it is made here
    and freed before the sweep.
    """
    height, width = radiance.shape[:2]
    if not 1 <= count <= height * width:
        raise ProbeError(f"light count must be between 1 and {height * width} (the pixel count), got {count}")
    if method not in METHODS:
        raise ProbeError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if not np.all(np.isfinite(rotation_euler_deg)):
        raise ProbeError(f"the rotation {tuple(rotation_euler_deg)} must be finite numbers of degrees")
    if not (np.isfinite(strength_scale) and strength_scale > 0.0):
        raise ProbeError(f"the strength must be a positive finite number, got {strength_scale}")
    if lookup_matrix is None:
        lookup_matrix = euler_xyz_matrix(rotation_euler_deg)
    lookup_matrix = np.asarray(lookup_matrix, np.float64)
    if not np.all(np.isfinite(lookup_matrix)) or np.linalg.det(lookup_matrix) == 0.0:
        raise ProbeError("the lookup matrix must be finite and invertible")
    if horizon_split and METHODS[method].fitted:
        raise ProbeError(f"the {method} method places its lights freely and cannot split at the horizon; "
                         "turn the horizon split off or use median-cut or variance")
    if horizon_split and not horizon_is_a_row(lookup_matrix):
        raise ProbeError("a horizon split needs a lookup that keeps the world's up axis (no rotation, or a "
                         "turn about Z only); this one tilts it")
    problem = count_problem(method, count)
    if problem:
        raise ProbeError(problem)
    regions = _regions(EnergyMap(radiance) if energy_map is None else energy_map, count, method, horizon_split)
    if METHODS[method].fitted:
        lights = fitted_lights(radiance, count, regions, lookup_matrix, strength_scale, irradiance_cells)
    else:
        lights = region_lights(radiance, regions, lookup_matrix, strength_scale, irradiance_cells)
    return LightSet(lights=lights, width=width, height=height, method=method,
                    strength_scale=float(strength_scale),
                    rotation_euler_deg=tuple(float(a) for a in rotation_euler_deg), horizon_split=horizon_split)


def count_problem(method, count):
    """Why ``method`` cannot place ``count`` lights whatever the probe, or None."""
    if METHODS[method].fitted and count > MAX_FIT_LIGHTS:
        return f"the {method} method places at most {MAX_FIT_LIGHTS} lights, got {count}; use the variance cut for more"
    return None


def _regions(energy_map, count, method, horizon_split):
    if horizon_split:
        return horizon_split_regions(energy_map, count, method)
    return METHODS[method].regions(energy_map, count)


def horizon_split_regions(energy_map, count, method):
    """Regions of ``method`` after a first cut at the horizon row.

    The median cut gives each side lights in proportion to its energy, so that every light
    still stands for about the same energy; the variance cut lets the two sides compete for
    cuts by their variance, as it does for any two regions.
    """
    halves = horizon_halves(energy_map.width, energy_map.height)
    if method == "variance":
        if count < 2:
            raise ProbeError(f"a horizon split needs at least 2 lights, got {count}")
        return variance_cut_regions(energy_map, count, initial_regions=list(halves))
    counts = share_counts(count, [energy_map.region_energy(*half) for half in halves],
                          [(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in halves])
    return [region for half, share in zip(halves, counts) for region in median_cut_regions(energy_map, share, half)]
