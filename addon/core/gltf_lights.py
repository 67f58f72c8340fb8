"""The light list as glTF 2.0: one KHR_lights_punctual directional light per light.

Written as plain JSON: the file holds no meshes or buffers, only nodes and the lights extension, so
a glTF library would add a dependency and no checking that the Khronos validator (run by the tests)
does not do. A ``.glb`` is the same JSON in the binary container (a 12-byte header and one JSON
chunk padded with spaces to 4 bytes). Units and axes are those of ``light_units``; everything
else the light list knows is kept under ``extras``: per light on its KHR light, the document's
top-level keys on the scene.
"""

import json
import os
import struct

from .light_units import blender_to_gltf, gltf_intensity_color, quaternion_z_to
from .output_file import write_bytes_atomically

ROOT_NAME = "MedianCutLights"
LIGHT_NAME = "Median Cut Light"  # followed by the light's index
GLB_MAGIC, GLB_VERSION, JSON_CHUNK = b"glTF", 2, b"JSON"


def gltf_document(document):
    """The glTF JSON (a dict) of a light-list document."""
    digits = len(str(max(len(document["lights"]) - 1, 0)))
    lights, nodes = [], []
    for index, light in enumerate(document["lights"]):
        name = f"{LIGHT_NAME} {index:0{digits}d}"
        intensity, color = gltf_intensity_color(light["rgb"])
        lights.append({"name": name, "type": "directional", "intensity": intensity, "color": list(color),
                       "extras": dict(light)})
        w, x, y, z = quaternion_z_to(blender_to_gltf(light["direction"]))
        nodes.append({"name": name, "rotation": [x, y, z, w],
                      "extensions": {"KHR_lights_punctual": {"light": index}}})
    root = {"name": ROOT_NAME, "children": list(range(1, len(nodes) + 1))}
    return {
        "asset": {"version": "2.0", "generator": "Median Cut Lights"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": lights}},
        "scene": 0,
        "scenes": [{"name": ROOT_NAME, "nodes": [0],
                    "extras": {key: value for key, value in document.items() if key != "lights"}}],
        "nodes": [root, *nodes],
    }


def gltf_bytes(document, binary=False):
    """The file contents: glTF JSON text, or a .glb container when ``binary``."""
    text = json.dumps(gltf_document(document), indent=None if binary else 1, allow_nan=False)
    if not binary:
        return (text + "\n").encode()
    chunk = text.encode()
    chunk += b" " * (-len(chunk) % 4)
    length = 12 + 8 + len(chunk)
    return struct.pack("<4sII", GLB_MAGIC, GLB_VERSION, length) + struct.pack("<I4s", len(chunk), JSON_CHUNK) + chunk


def write_gltf(path, document):
    """Write ``document`` as glTF: binary for a .glb name, JSON text otherwise."""
    binary = os.path.splitext(os.fspath(path))[1].lower() == ".glb"
    write_bytes_atomically(path, gltf_bytes(document, binary=binary))
