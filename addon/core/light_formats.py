"""The file formats a light list is written in, by key: what the CLI's --format and the export
operator's format choose from, and the one place that picks a writer.

The format follows the file name's suffix unless one is named. Writers are imported when used,
so that USD's pxr is only needed by whoever writes USD. Nothing is written that a format's readers
would not read back: every number finite, every light's rgb to float precision (require_readable).
"""

import importlib
import math
import os
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .light_units import blender_sun_read_back, gltf_read_back, usd_read_back
from .probe import ProbeError

READ_BACK_TOLERANCE = 2.0 ** -22  # of a light's brightest channel: a few roundings to single precision


@dataclass(frozen=True)
class LightFormat:
    key: str
    label: str
    suffixes: tuple  # the first is the one given to a new file name
    description: str
    writer: str  # "module:function" in this package, called as function(path, document)
    read_back: Callable = None  # light-list light -> the rgb its readers get back; None: rgb as written


FORMATS = {
    "json": LightFormat("json", "Light List JSON", (".json",),
                        "This add-on's light list: every light's direction, irradiance, size and region",
                        "light_list:write_json_atomically"),
    "usd": LightFormat("usd", "USD", (".usda", ".usd", ".usdc"),
                       "Universal Scene Description: one UsdLuxDistantLight per light (.usda text, "
                       ".usdc/.usd binary)", "usd_lights:write_usd", usd_read_back),
    "gltf": LightFormat("gltf", "glTF 2.0", (".gltf", ".glb"),
                        "glTF 2.0: one KHR_lights_punctual directional light per light (.gltf text, .glb binary)",
                        "gltf_lights:write_gltf", gltf_read_back),
}
DEFAULT_FORMAT = "json"
USD_NAMES = "name the file .usda, .usdc or .usd"  # FORMATS["usd"].suffixes, as the advice in a refusal


def format_of_suffix(path):
    """The key of the format whose suffix ``path`` ends in, or None."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    return next((key for key, light_format in FORMATS.items() if suffix in light_format.suffixes), None)


def chosen_format(path, key=None):
    """The format to write ``path`` in: ``key`` if given, else the suffix's, else JSON. Raises
    ProbeError (one line) for an unknown key, a format that cannot be written here, a .usdz
    name (a zip package of a stage and its files, which no writer here makes: text in it would
    not open), or USD under a name that is not .usda, .usdc or .usd (USD tools pick a file's
    format by its suffix, and would not open it)."""
    suffix = os.path.splitext(os.fspath(path))[1].lower()
    if suffix == ".usdz":
        raise ProbeError(f"{os.fspath(path)}: USDZ packages are not written; {USD_NAMES}")
    key = key or format_of_suffix(path) or DEFAULT_FORMAT
    if key not in FORMATS:
        raise ProbeError(f"unknown light-list format {key!r} (choose from {', '.join(FORMATS)})")
    if key == "usd" and suffix not in FORMATS["usd"].suffixes:
        raise ProbeError(f"{os.fspath(path)}: USD tools open a file by its suffix and would not open this one; "
                         f"{USD_NAMES}")
    reason = unavailable_reason(key)
    if reason is not None:
        raise ProbeError(f"{os.fspath(path)}: {reason}")
    return key


def unavailable_reason(key):
    """Why the format ``key`` cannot be written in this Python, or None when it can."""
    if key != "usd":
        return None
    try:
        importlib.import_module("pxr.UsdLux")
    except ImportError as error:
        return (f"writing USD needs the pxr module (Blender ships it; in plain Python pip install usd-core), "
                f"and importing it failed: {error}")
    return None


def write_light_list(path, document, key=None):
    """Write a light-list document to ``path`` in the chosen format (see chosen_format), once it is
    known to hold it (see require_readable)."""
    key = chosen_format(path, key)
    require_readable(document, key)
    module_name, function_name = FORMATS[key].writer.split(":")
    writer = getattr(importlib.import_module(f".{module_name}", __package__), function_name)
    writer(path, document)


def require_readable(document, key):
    """ProbeError (one line) unless the format ``key`` holds the light-list ``document``: every
    number finite (no format has infinity or NaN), and every light's rgb as the format's readers
    multiply it back from the numbers it stores, to float precision."""
    where, value = next(_non_finite_numbers(document), (None, None))
    if where is not None:
        raise ProbeError(f"the light list's {where} is {value}, which no format holds; use a strength nearer 1")
    light_format = FORMATS[key]
    if light_format.read_back is not None:
        _require_read_back(document, light_format.label, light_format.read_back,
                           "use a strength nearer 1, or another format")


def require_blender_suns_hold(document):
    """ProbeError (one line) unless Blender's sun lamps, whose Strength and Color are single
    precision, give back every light's rgb of ``document`` to float precision."""
    _require_read_back(document, "Blender's sun lamps", blender_sun_read_back, "use a world strength nearer 1")


def _require_read_back(document, label, read_back, advice):
    for index, light in enumerate(document["lights"]):
        rgb = np.asarray(light["rgb"], np.float64)
        read = read_back(light)
        if not np.all(np.abs(read - rgb) <= READ_BACK_TOLERANCE * np.max(rgb)):
            raise ProbeError(f"{label} cannot hold light {index}'s irradiance rgb ({_numbers(rgb)}): it would read "
                             f"back as ({_numbers(read)}); {advice}")


def _non_finite_numbers(value, where=""):
    """(where, number) of every infinite or NaN float in a JSON-like ``value`` ("lights[3].rgb[0]")."""
    if isinstance(value, float) and not math.isfinite(value):
        yield where, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _non_finite_numbers(item, f"{where}.{key}" if where else str(key))
    elif isinstance(value, (list, tuple)):
        for index, item in enumerate(value):
            yield from _non_finite_numbers(item, f"{where}[{index}]")


def _numbers(values):
    return ", ".join(f"{float(value):.6g}" for value in values)


def with_format_suffix(path, key):
    """``path`` renamed to end in one of the format's suffixes (kept when it already does)."""
    stem, suffix = os.path.splitext(os.fspath(path))
    if suffix.lower() in FORMATS[key].suffixes:
        return os.fspath(path)
    return (stem if format_of_suffix(path) else os.fspath(path)) + FORMATS[key].suffixes[0]
