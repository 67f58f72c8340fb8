"""The one entry point from radiance pixels to a light set, shared by the CLI and the add-on."""

import numpy as np

from .energy import EnergyMap
from .lights import LightSet, region_lights
from .median_cut import median_cut_regions
from .probe import ProbeError
from .sphere import euler_xyz_matrix
from .variance_cut import variance_cut_regions

METHODS = {"median-cut": median_cut_regions, "variance": variance_cut_regions}


def extract_lights(radiance, count, method="median-cut", rotation_euler_deg=(0.0, 0.0, 0.0),
                   lookup_matrix=None, strength_scale=1.0, irradiance_cells=None):
    """Split validated radiance (H x W x 3 float32, row 0 at the top) into ``count`` lights.

    The probe is seen through a Mapping node rotation (``rotation_euler_deg``, Blender XYZ
    Euler in degrees) or, for anything more general, an explicit ``lookup_matrix`` taking
    world directions to image directions; ``strength_scale`` is the Background strength.
    ``irradiance_cells`` (irradiance.CoarseCells) is filled from the same sweep as the lights.
    """
    height, width = radiance.shape[:2]
    if not 1 <= count <= height * width:
        raise ProbeError(f"light count must be between 1 and {height * width} (the pixel count), got {count}")
    if method not in METHODS:
        raise ProbeError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if lookup_matrix is None:
        lookup_matrix = euler_xyz_matrix(rotation_euler_deg)
    regions = METHODS[method](EnergyMap(radiance), count)  # the energy map is freed before the lights' sweep
    lights = region_lights(radiance, regions, np.asarray(lookup_matrix, np.float64), strength_scale,
                           irradiance_cells)
    return LightSet(lights=lights, width=width, height=height, method=method,
                    strength_scale=float(strength_scale),
                    rotation_euler_deg=tuple(float(a) for a in rotation_euler_deg))
