"""The one step from a world's maps to its lights and their light list.

The command line reads probe files and the add-on reads a world's images; from their pixels
on, both go the same way: mix the maps into one world map, cut it into lights, measure the
lights' irradiance error, and describe them as a light-list document.
"""

import os
import time
from dataclasses import dataclass, fields, replace

import numpy as np

from .energy import EnergyMap
from .extract import METHODS, extract_lights
from .horizon import horizon_is_a_row
from .irradiance import CoarseCells, ProbeIrradiance, irradiance_error
from .light_formats import DEFAULT_FORMAT, require_readable
from .light_list import light_list_document
from .lights import LightSet
from .mapping import rotation_euler_degrees
from .probe import prepare_radiance
from .probe_file import file_sha256, read_probe_pixels
from .sphere import euler_xyz_matrix
from .sun_disc import add_point_light
from .world_mix import MapSource, WorldMap, mix_world_maps


@dataclass
class WorldLights:
    """The lights of a world map, their irradiance error, and whether the horizon split asked for was
    made (it needs a lookup that keeps the up axis, two lights and a cut, not a fitted, method)."""
    world_map: WorldMap
    light_set: LightSet
    irradiance_error: dict
    horizon_split: bool


@dataclass
class DerivedWorld:
    """What a world map gives every light count, method, shadow rule and horizon split alike. With
    ``keep`` its energy map and the probe's irradiance at the error's normals stay here after the first
    run, so that the next one (the add-on's, blender/world_cache.py) skips them, and so do the last
    run's lights, for a rerun that changes nothing they depend on (only the shadows, say); without,
    the energy map is freed before the sweep, as the command line wants for its peak memory."""
    world_map: WorldMap
    keep: bool = False
    energy_map: EnergyMap = None
    probe_irradiance: ProbeIrradiance = None
    last_lights: tuple = None  # (the settings world_lights was given, the WorldLights it made)

    @property
    def nbytes(self):
        """The memory of its arrays: the world map's radiance, the energy map and its remembered cumulatives."""
        energy = self.energy_map
        kept = 0 if energy is None else energy.energy.nbytes + sum(c.nbytes for c in energy.cumulatives.values())
        return self.world_map.radiance.nbytes + kept


def derive_world(sources, constant_rgb=(0.0, 0.0, 0.0), keep=False, point_lights=()):
    """The DerivedWorld of ``sources`` (world_mix.MapSource) mixed with a uniform ``constant_rgb``;
    ``point_lights``, pairs of a world direction and an irradiance RGB, are added to the map
    (sun_disc.add_point_light: a sky's sun disc, too small for its pixels)."""
    world = mix_world_maps(sources, constant_rgb)
    for direction, irradiance_rgb in point_lights:
        world = replace(world, radiance=add_point_light(world.radiance, world.lookup_matrix @ np.asarray(direction),
                                                        np.asarray(irradiance_rgb) / world.strength_scale))
    return DerivedWorld(world, keep)


def world_lights(world, count, method, horizon_split=False, strength=1.0, rotation_euler_deg=None):
    """Cut the DerivedWorld ``world`` into ``count`` lights by ``method``. ``strength`` scales the whole
    world; ``rotation_euler_deg`` is the rotation the light list records (by default the one the map's
    lookup holds). Whatever ``world`` already holds gives the same bits as computing it afresh."""
    settings = (count, method, bool(horizon_split), float(strength), rotation_euler_deg)
    if world.last_lights is not None and world.last_lights[0] == settings:
        return world.last_lights[1]
    world_map = world.world_map
    radiance = world_map.radiance
    split = horizon_split and count > 1 and not METHODS[method].fitted and horizon_is_a_row(world_map.lookup_matrix)
    if rotation_euler_deg is None:
        rotation_euler_deg = rotation_euler_degrees(world_map.lookup_matrix)
    if world.keep and world.energy_map is None:
        world.energy_map = EnergyMap(radiance)
    # the irradiance error's cells are filled in extract_lights' own sweep over the image, when not known yet
    cells = CoarseCells(*radiance.shape[:2]) if world.probe_irradiance is None else None
    light_set = extract_lights(radiance, count, method=method, rotation_euler_deg=rotation_euler_deg,
                               lookup_matrix=world_map.lookup_matrix,
                               strength_scale=strength * world_map.strength_scale, horizon_split=split,
                               irradiance_cells=cells, energy_map=world.energy_map)
    probe_irradiance = ProbeIrradiance(cells=cells) if cells is not None else world.probe_irradiance
    if world.keep:
        world.probe_irradiance = probe_irradiance
    error = irradiance_error(probe_irradiance, light_set, lookup_matrix=world_map.lookup_matrix)
    made = WorldLights(world_map, light_set, error, split)
    if world.keep:
        world.last_lights = (settings, made)
    return made


@dataclass(frozen=True)
class ExtractionOptions:
    """How probe files become lights: the settings the extract commands share."""
    count: int = 64
    method: str = "median-cut"
    rotation: tuple = (0.0, 0.0, 0.0)  # a Mapping node's XYZ Euler rotation, degrees
    strength: float = 1.0  # the Background strength
    horizon_split: bool = False
    sun_angle: str = "region"  # a lights.SUN_ANGLE_RULES name
    angle_scale: float = 1.0
    force_aspect: bool = False  # accept an image that is not 2:1
    format: str = DEFAULT_FORMAT  # the light_formats key the light list is for: it must hold the lights

    @classmethod
    def of(cls, settings):
        """The options named in ``settings``, a parsed command line or a dict."""
        get = settings.get if isinstance(settings, dict) else lambda name: getattr(settings, name)
        return cls(**{field.name: get(field.name) for field in fields(cls)})


@dataclass
class ProbeFileLights:
    """What probe_file_lights made: the light list, the lights and the radiance they were cut from,
    timings, and a warning to show (or None)."""
    document: dict
    light_set: LightSet
    radiance: np.ndarray
    seconds: dict  # read, extract
    warning: str = None


def probe_file_lights(probe_paths, weights, options, recorded=None):
    """The light list of the probe files ``probe_paths`` lit together (their ``weights`` as a Mix or Add
    Shader's), under ExtractionOptions ``options``; ProbeError where its format cannot hold it. ``recorded``: the
    (path, sha256) the document gives each probe where the files read are copies of them (a cluster worker's)."""
    started = time.perf_counter()
    lookup = euler_xyz_matrix(options.rotation)
    sources = [MapSource(prepare_radiance(read_probe_pixels(path), options.force_aspect, name=path), weight, lookup)
               for path, weight in zip(probe_paths, weights)]
    loaded = time.perf_counter()
    made = world_lights(derive_world(sources), options.count, options.method, options.horizon_split,
                        strength=options.strength, rotation_euler_deg=options.rotation)
    warning = None
    if options.horizon_split and not made.horizon_split:
        warning = ("one light cannot be split at the horizon" if options.count == 1 else
                   f"the {options.method} method places its lights freely: no horizon split"
                   if METHODS[options.method].fitted else
                   "--rotation tilts the world's up axis, so its horizon is no row of the image: no horizon split")
    radiance = made.world_map.radiance
    largest = next(k for k, source in enumerate(sources) if source.radiance.shape[:2] == radiance.shape[:2])
    recorded = recorded or [(os.path.abspath(path), None) for path in probe_paths]
    recorded = [(path, sha256 or file_sha256(read)) for (path, sha256), read in zip(recorded, probe_paths)]
    extra = {"irradiance_error": made.irradiance_error}
    if len(sources) > 1:
        extra["sources"] = [{"path": path, "sha256": sha256, "weight": weight,
                             "width": source.radiance.shape[1], "height": source.radiance.shape[0]}
                            for (path, sha256), weight, source in zip(recorded, weights, sources)]
    document = light_list_document(made.light_set, *recorded[largest], extra=extra, sun_angle_rule=options.sun_angle,
                                   sun_angle_scale=options.angle_scale)
    require_readable(document, options.format)
    seconds = {"read": loaded - started, "extract": time.perf_counter() - loaded}
    return ProbeFileLights(document, made.light_set, radiance, seconds, warning)
