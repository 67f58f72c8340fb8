"""What a comparison is made of, without bpy: its renders (variants), their names and files, and
their entries in results.json.

The runner, the render process, the cluster and the report all speak of renders in these
terms, so a variant travels to a worker as itself and is named the same on every page and line.
"""

import dataclasses
import hashlib
import os
import re
from dataclasses import dataclass
from typing import Optional

from ..core.extract import METHODS
from ..core.lights import SUN_ANGLE_RULES

RESULTS = "results.json"
ENGINES = {"CYCLES": "Cycles", "EEVEE": "EEVEE"}  # Blender's engine: how pages and lines name it
RENDER_METHODS = ("reference", "world", "lamps")  # a converged world render, a world render, lamps
LAMP_METHODS = tuple(METHODS)
SHADOWS = tuple(SUN_ANGLE_RULES)
DEFAULT_SHADOWS = "hard"  # the add-on's default (addon/blender/properties.py)
DEFAULT_ANGLE_SCALE = 1.0
REFLECTIONS = ("world", "lamps")  # glossy rays see the world HDRI (lamps light diffuse only), or only the lamps
HORIZON_SPLITS = {"yes": True, "no": False}
DEFAULT_HORIZON_SPLIT = "no"  # the add-on's default
MATERIALS = ("scene", "diffuse")
DIFFUSE_ALBEDO = 0.7  # --materials diffuse: every material a grey Lambertian of the course's matte albedo
REFERENCE_SEED = 1
WORLD_IN_BLEND = re.compile(r"^(.*?\.blend):(.+)$", re.DOTALL | re.IGNORECASE)  # FILE.blend:WORLD
IDENTITY = ("probe", "engine", "method", "split", "horizon_split", "shadow_softness", "angle_scale", "reflections",
            "count", "samples")  # one render's key


def world_in_blend(probe):
    """(FILE.blend, WORLD) where a probe names a world in a .blend file ("FILE.blend:WORLD"), else None
    for a probe image."""
    found = WORLD_IN_BLEND.match(probe)
    return (found.group(1), found.group(2)) if found else None


def world_probe_name(blend_path, world_name):
    """The probe that is world ``world_name`` of ``blend_path``: "FILE.blend:WORLD"."""
    return f"{blend_path}:{world_name}"


def probe_file(probe):
    """The file a probe is read from: its image, or the .blend holding its world."""
    world = world_in_blend(probe)
    return world[0] if world else probe


def with_probe_file(probe, path):
    """The same probe read from ``path``, a copy of its file (a cluster worker's)."""
    world = world_in_blend(probe)
    return world_probe_name(path, world[1]) if world else path


@dataclass(frozen=True)
class Variant:
    probe: str  # an image file, or "FILE.blend:WORLD" (world_in_blend)
    engine: str  # an ENGINES key; the reference is always Cycles
    method: str  # a RENDER_METHODS name
    count: Optional[int]  # lamps only
    samples: int  # Cycles path samples, EEVEE render samples
    split: Optional[str] = None  # lamps only: a LAMP_METHODS name
    horizon_split: Optional[bool] = None  # lamps only: whether the probe was cut at the horizon first
    shadow_softness: Optional[str] = None  # lamps only: a SHADOWS name
    angle_scale: Optional[float] = None  # region and spread lamps only: the factor on each sun's angle
    reflections: Optional[str] = None  # lamps only: a REFLECTIONS name

    @property
    def seed(self):
        """The reference's own seed: sharing its first samples would flatter the world renders' error."""
        return REFERENCE_SEED if self.method == "reference" else 0

    @property
    def key(self):
        return tuple(getattr(self, name) for name in IDENTITY)

    def describe(self, probe_name):
        return f"{probe_name} {render_name(dataclasses.asdict(self))}"


@dataclass(frozen=True)
class RenderSettings:
    """What every render of a run shares besides its variant."""
    scene: str  # the .blend file
    rotation: tuple  # the probes' Mapping rotation, XYZ Euler degrees
    materials: str  # a MATERIALS name
    resolution_percent: int


def plan(options):
    """Every render the options ask for, each probe's reference first (the others are measured against it)."""
    variants = []
    for probe in options.probes:
        variants.append(Variant(probe, "CYCLES", "reference", None, options.reference_samples))
        for engine in options.engines:
            world_samples = options.world_samples if engine == "CYCLES" else [options.samples]
            variants += [Variant(probe, engine, "world", None, samples) for samples in world_samples]
            variants += [Variant(probe, engine, "lamps", count, options.samples, split, horizon, softness, scale,
                                 reflections)
                         for split in options.lamp_methods for horizon in options.horizon_split
                         for softness, scale in lamp_shadows(options) for reflections in options.reflections
                         for count in options.counts]
    return variants


def lamp_shadows(options):
    """The (shadow_softness, angle_scale) of each row of lamp renders: hard has no scale, region and spread
    one per --angle-scales, widest first."""
    shadows = []
    for softness in options.shadow_softness:
        shadows += [(softness, None)] if softness == "hard" else [(softness, scale) for scale in options.angle_scales]
    return shadows


def shadow_label(softness, scale):
    """"hard", "region ×0.5" or "spread ×1", as pages, plots and progress lines name a row's shadows."""
    return "hard" if softness == "hard" else f"{softness} ×{scale:g}"


def entry_key(entry):
    """The key of a results.json entry, equal to its Variant's key."""
    return tuple(entry[name] for name in IDENTITY)


def new_entry(variant, resolution):
    return {**dataclasses.asdict(variant), "seed": variant.seed, "resolution": resolution, "engine_settings": None,
            "render_seconds": None, "setup_seconds": None, "lights": None, "image": None, "exr": None,
            "error_image": None, "rmse": None, "rel_mse": None, "rel_mse_trimmed": None, "mean_bias": None,
            "flip": None, "irradiance_error": None, "error": None}


def is_results_document(document):
    """Whether a loaded results.json has the shape this runner writes (older versions included)."""
    return (isinstance(document, dict) and isinstance(document.get("settings"), dict)
            and isinstance(document.get("renders"), list)
            and all(isinstance(entry, dict) and {"probe", "method", "count", "samples", "exr"} <= set(entry)
                    for entry in document["renders"]))


def upgraded(entry, settings):
    """An entry of an older results.json in today's terms: the fields of a variant's identity that it
    lacks come from the run's settings (one engine, median-cut lamps without a horizon split, one
    shadow rule at angle scale 1, one reflection rule), and shadow names are lower case."""
    lamps = entry["method"] == "lamps"
    softness = settings.get("shadow_softness", "HARD").lower()
    reflections = "world" if settings.get("world_in_reflections") else "lamps"
    defaults = {"engine": settings.get("engine", "CYCLES"), "split": "median-cut" if lamps else None,
                "horizon_split": False if lamps else None, "shadow_softness": softness if lamps else None,
                "angle_scale": 1.0 if lamps and softness == "region" else None,
                "reflections": reflections if lamps else None, "engine_settings": None}
    upgraded_entry = {**defaults, **entry}
    if upgraded_entry["shadow_softness"]:
        upgraded_entry["shadow_softness"] = upgraded_entry["shadow_softness"].lower()
    return upgraded_entry


def n_of(entry):
    """A render's N: its lamps, or its samples per pixel."""
    return entry["count"] if entry["method"] == "lamps" else entry["samples"]


def row_of(entry):
    """("reference",), (engine, "world") or for lamps (engine, "lamps", split, horizon_split, shadow_softness,
    angle_scale, reflections): ("EEVEE", "lamps", "median-cut", False, "region", 0.5, "world")."""
    if entry["method"] == "lamps":
        return (entry["engine"], "lamps", entry["split"], entry["horizon_split"], entry["shadow_softness"],
                entry["angle_scale"], entry["reflections"])
    if entry["method"] == "world":
        return entry["engine"], "world"
    return ("reference",)


def row_order(row):
    """The reference; then per engine its world HDRI, then its lamps by way of placing them, without the
    horizon split first, hard before region before spread, widest first, world reflections first."""
    if row == ("reference",):
        return (0,)
    engines = list(ENGINES)
    if row[1] == "world":
        return (1, engines.index(row[0]), 0)
    engine, _, split, horizon, softness, scale, reflections = row
    return (1, engines.index(engine), 1, LAMP_METHODS.index(split), bool(horizon), SHADOWS.index(softness),
            -(scale or 0.0), REFLECTIONS.index(reflections))


def rows_of(entries):
    return sorted({row_of(e) for e in entries}, key=row_order)


def row_name(row):
    """"reference", "Cycles world HDRI", "EEVEE median-cut, hard", "Cycles variance, horizon, region ×0.5,
    lamps only"."""
    if row == ("reference",):
        return "reference"
    if row[1] == "world":
        return f"{ENGINES[row[0]]} world HDRI"
    engine, _, split, horizon, softness, scale, reflections = row
    return (f"{ENGINES[engine]} {split}{', horizon' if horizon else ''}, {shadow_label(softness, scale)}"
            + (", lamps only" if reflections == "lamps" else ""))


def render_name(entry):
    """One render as lines and captions name it: its row, N and samples ("Cycles median-cut, hard, 16 lamps,
    16 spp"; "Cycles world HDRI, 64 spp"; "reference, 1024 spp")."""
    samples = f"{entry['samples']} {'spp' if entry['engine'] == 'CYCLES' else 'samples'}"
    lamps = f"{entry['count']} lamps, " if entry["method"] == "lamps" else ""
    return f"{row_name(row_of(entry))}, {lamps}{samples}"


def regions_key(entry):
    """The lamps' regions of a lamp entry, shared by its engine, shadow and reflection rows:
    "median-cut", or "median-cut+horizon" where the probe was cut at the horizon first."""
    return entry["split"] + ("+horizon" if entry["horizon_split"] else "")


def regions_order(key):
    split, _, horizon = key.partition("+")
    return LAMP_METHODS.index(split), bool(horizon)


def probe_names(probes):
    """How tables and progress lines name each probe: its file name, or as much of its path as
    tells it from the others ("a/probes/sky.hdr" and "b/probes/sky.hdr"); a world by its .blend
    and name ("scenes.blend:Sky")."""
    tails = distinguishing_tails([_probe_as_path(probe) for probe in probes], 1)
    names = {}
    for probe, tail in zip(probes, tails):
        world = world_in_blend(probe)
        if world is not None:
            tail = tail if len(tail) > 1 else [os.path.basename(world[0])] + tail
            tail = tail[:-2] + [f"{tail[-2]}:{tail[-1]}"]
        names[probe] = "/".join(tail)
    return names


def _probe_as_path(probe, suffix=True):
    """A world "a/scenes.blend:Sky" as if it were a file "a/scenes.blend/Sky" (without ``suffix``,
    "a/scenes/Sky"), so that paths tell worlds apart as they tell images apart."""
    world = world_in_blend(probe)
    if world is None:
        return probe if suffix else os.path.splitext(probe)[0]
    blend = world[0] if suffix else os.path.splitext(world[0])[0]
    return os.path.join(blend, world[1].replace(os.sep, "_"))


def probe_labels(probes):
    """A file-name-safe label for each probe, unique even on a case-insensitive file system: its
    folder and name ("world-forest", "probulator-grace"), with more parent folders where two
    probes would share one, and a hash of the path where nothing else tells them apart."""
    stems = [_probe_as_path(probe, suffix=False) for probe in probes]
    labels = [re.sub(r"[^A-Za-z0-9_.-]+", "_", "-".join(part for part in tail if part))
              for tail in distinguishing_tails(stems, 2)]
    folded = [label.lower() for label in labels]
    return {probe: label + (f"-{hashlib.sha1(probe.encode()).hexdigest()[:8]}" if folded.count(label.lower()) > 1
                            else "") for probe, label in zip(probes, labels)}


def distinguishing_tails(paths, shortest):
    """The last parts of each path: at least ``shortest``, and as many more as it takes for no
    other path to end the same way (ignoring case)."""
    folded = [os.path.normpath(path).lower().split(os.sep) for path in paths]
    tails = []
    for index, parts in enumerate(folded):
        others = [other for other_index, other in enumerate(folded) if other_index != index]
        length = min(shortest, len(parts))
        while length < len(parts) and any(other[-length:] == parts[-length:] for other in others):
            length += 1
        tails.append(os.path.normpath(paths[index]).split(os.sep)[-length:])
    return tails


def output_stem(variant, label):
    """A render's files under --out, without suffix: renders/LABEL/ENGINE-METHOD…-sSAMPLES."""
    name = variant.method
    if variant.method == "lamps":
        shadows = "hard" if variant.shadow_softness == "hard" else f"{variant.shadow_softness}-x{variant.angle_scale:g}"
        name = (f"{variant.method}-{variant.split}{'-horizon' if variant.horizon_split else ''}-{shadows}"
                f"{'-lamps-only' if variant.reflections == 'lamps' else ''}-n{variant.count:03d}")
    return os.path.join("renders", label, f"{variant.engine.lower()}-{name}-s{variant.samples:04d}")
