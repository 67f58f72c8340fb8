"""The light-list JSON: the product's interchange format for other renderers and engines.

Documented in docs/light-list-format.md. Version 1 keys are fixed; readers must
ignore keys they do not know, so later versions only add.
"""

import json
import os
from dataclasses import fields

from .output_file import write_bytes_atomically

from .lights import Light, LightSet, sun_angle, sun_strength

FORMAT = "median-cut-lights"
VERSION = 1


def light_list_document(light_set, source_path, source_sha256, extra=None, sun_angle_rule="region",
                        sun_angle_scale=1.0):
    """The JSON-ready dict for a LightSet computed from the probe at ``source_path``; each light's
    ``sun_angle`` is the angle a sun gets under ``sun_angle_rule`` times ``sun_angle_scale``."""
    document = {
        "format": FORMAT,
        "version": VERSION,
        "source": {"path": os.fspath(source_path), "width": light_set.width, "height": light_set.height,
                   "sha256": source_sha256},
        "method": light_set.method,
        "count": len(light_set.lights),
        "strength_scale": light_set.strength_scale,
        "rotation_euler_deg": list(light_set.rotation_euler_deg),
        "horizon_split": light_set.horizon_split,
        "sun_angle_rule": {"rule": sun_angle_rule, "scale": sun_angle_scale},
        "total_rgb": list(light_set.total_rgb),
        "lights": [_light_entry(light, sun_angle(light, sun_angle_rule, sun_angle_scale))
                   for light in light_set.lights],
    }
    document.update(extra or {})
    return document



def _light_entry(light, angle):
    """One light of the document, with the angle and Strength of the Blender sun standing for it."""
    return {"direction": list(light.direction), "rgb": list(light.rgb), "strength": light.strength,
            "color": list(light.color), "solid_angle": light.solid_angle, "angle": light.angle,
            "spread_angle": light.spread_angle, "sun_angle": angle,
            "sun_strength": sun_strength(light.strength, angle),
            "region": list(light.region), "centroid_px": list(light.centroid_px)}


def read_earlier_json(path):
    """The JSON document (any JSON value, null included) an earlier run left at ``path``, a ledger
    it resumes from; ValueError, its message the whole line, where the file cannot be read."""
    try:
        with open(path, encoding="utf-8") as stream:
            return json.load(stream)
    except (OSError, ValueError) as error:
        raise ValueError(f"cannot read {path} ({error}); pass --force to start afresh") from None


def write_json_atomically(path, document):
    """Write ``document`` to ``path`` all or nothing (see output_file). NaN and infinity are
    refused (ValueError): they are not JSON, and no reader could use them."""
    write_bytes_atomically(path, (json.dumps(document, indent=1, allow_nan=False) + "\n").encode())


def read_light_list(path):
    """Load and check a light-list file; raises ValueError naming what is wrong."""
    with open(path, encoding="utf-8") as stream:
        document = json.load(stream)
    if document.get("format") != FORMAT:
        raise ValueError(f"{path}: not a {FORMAT} file")
    if document.get("version", 0) > VERSION:
        raise ValueError(f"{path}: version {document['version']} is newer than this reader ({VERSION})")
    if document.get("count") != len(document.get("lights", ())):
        raise ValueError(f"{path}: count does not match the number of lights")
    return document


def light_set_from_document(document):
    """The LightSet a light-list document was written from (its lights as written): to score or
    draw what was exported. Keys a Light has no field for (sun_angle) are left out; light lists
    from before spread angles existed get spread 0."""
    names = {field.name for field in fields(Light)}
    lights = [Light(**{"spread_angle": 0.0,
                       **{name: tuple(value) if isinstance(value, list) else value for name, value in light.items()
                          if name in names}}) for light in document["lights"]]
    return LightSet(lights=lights, width=document["source"]["width"], height=document["source"]["height"],
                    method=document["method"], strength_scale=document["strength_scale"],
                    rotation_euler_deg=tuple(document["rotation_euler_deg"]),
                    horizon_split=document.get("horizon_split", False))
