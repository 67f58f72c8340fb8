"""The file formats a light list is written in, by key: what the CLI's --format and the export
operator's format choose from, and the one place that picks a writer.

The format follows the file name's suffix unless one is named. Writers are imported when used,
so that USD's pxr is only needed by whoever writes USD.
"""

import importlib
import os
from dataclasses import dataclass

from .probe import ProbeError


@dataclass(frozen=True)
class LightFormat:
    key: str
    label: str
    suffixes: tuple  # the first is the one given to a new file name
    description: str
    writer: str  # "module:function" in this package, called as function(path, document)


FORMATS = {
    "json": LightFormat("json", "Light List JSON", (".json",),
                        "This add-on's light list: every light's direction, irradiance, size and region",
                        "light_list:write_json_atomically"),
    "usd": LightFormat("usd", "USD", (".usda", ".usd", ".usdc"),
                       "Universal Scene Description: one UsdLuxDistantLight per light (.usda text, "
                       ".usdc/.usd binary)", "usd_lights:write_usd"),
    "gltf": LightFormat("gltf", "glTF 2.0", (".gltf", ".glb"),
                        "glTF 2.0: one KHR_lights_punctual directional light per light (.gltf text, .glb binary)",
                        "gltf_lights:write_gltf"),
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
    """Write a light-list document to ``path`` in the chosen format (see chosen_format)."""
    module_name, function_name = FORMATS[chosen_format(path, key)].writer.split(":")
    writer = getattr(importlib.import_module(f".{module_name}", __package__), function_name)
    writer(path, document)


def with_format_suffix(path, key):
    """``path`` renamed to end in one of the format's suffixes (kept when it already does)."""
    stem, suffix = os.path.splitext(os.fspath(path))
    if suffix.lower() in FORMATS[key].suffixes:
        return os.fspath(path)
    return (stem if format_of_suffix(path) else os.fspath(path)) + FORMATS[key].suffixes[0]
