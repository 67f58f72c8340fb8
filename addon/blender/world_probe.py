"""Finding the HDRI that lights a world the way Cycles sees it.

From the active World Output the shader is followed through reroutes, muted nodes, node
groups and Mix/Add Shaders to a Background node, and from its Color to an Environment
Texture with an image. Along the way the Background strength (times a constant Mix factor)
and every Mapping node and the texture's own texture mapping are collected into the
lookup matrix of the core. Anything the lights could not reproduce is a ProbeError whose
message names the node to change.
"""

import functools
import hashlib
import os
from dataclasses import dataclass

import bpy
import numpy as np

from ..core.mapping import axis_mapping_matrix, vector_transform_matrix
from ..core.probe import ProbeError, prepare_radiance
from ..core.probe_file import EXR_MAGIC, file_sha256, read_exr
from ..core.srgb import srgb_to_linear

# Colour-space names under which Blender's default OCIO configuration stores values unchanged
# (the scene-linear space); other spaces are read through image.pixels, which Blender converts.
SCENE_LINEAR_SPACES = frozenset({"Linear Rec.709", "Linear", "scene_linear"})
# World texture coordinates that are the view direction (with no object set).
DIRECTION_COORDINATES = frozenset({"Generated", "Object"})


@dataclass(frozen=True)
class WorldProbe:
    """Where a world's lighting comes from."""

    world: bpy.types.World
    background: bpy.types.Node
    texture: bpy.types.Node  # the Environment Texture
    image: bpy.types.Image
    lookup_matrix: np.ndarray  # 3 x 3, world direction -> image lookup direction
    strength: float  # Background strength times the Mix Shader weights on the way


@dataclass(frozen=True)
class ProbePixels:
    """Validated radiance of a world image and where it came from (for the light-list JSON)."""

    radiance: np.ndarray  # H x W x 3 float32 scene-linear, row 0 at the top
    source_path: str
    sha256: str
    reader: str  # "OpenEXR" or "image.pixels"


@dataclass(frozen=True)
class _Source:
    node: object  # node whose output feeds the socket; None where the socket holds a value
    socket: object  # that output, or the unlinked input socket whose default_value applies
    groups: tuple  # group nodes entered on the way, innermost last


def find_world_probe(world):
    """The WorldProbe of ``world``; raises ProbeError saying what is missing."""
    if world is None:
        raise ProbeError("The scene has no world: add one in World Properties and give it an Environment Texture")
    tree = world.node_tree
    if tree is None or (bpy.app.version < (5, 0, 0) and not world.use_nodes):
        raise ProbeError(f"World '{world.name}' does not use nodes: click Use Nodes in World Properties and "
                         "connect an Environment Texture to its Background")
    output = tree.get_output_node("CYCLES")
    if output is None:
        raise ProbeError(f"World '{world.name}' has no active World Output node")
    seen = []
    for background, groups, weight in _backgrounds(output.inputs["Surface"], (), 1.0):
        color = _source(background.inputs["Color"], groups)
        if color.node is not None and color.node.type == "TEX_ENVIRONMENT":
            return _probe(world, background, color, weight)
        seen.append(f"Background '{background.name}' gets its color from "
                    + ("a fixed value" if color.node is None else f"'{color.node.name}' ({color.node.bl_label})"))
    if not seen:
        raise ProbeError(f"World '{world.name}': no Background shader is connected to the World Output")
    raise ProbeError(f"World '{world.name}' has no Environment Texture feeding a Background: "
                     + "; ".join(seen))


def read_probe_pixels(image):
    """ProbePixels of ``image``: an EXR on disk through OpenEXR, anything else (packed,
    generated, .hdr, 8-bit) through ``image.pixels`` as Blender decodes it for rendering."""
    if image.source not in ("FILE", "GENERATED"):
        raise ProbeError(f"Image '{image.name}' is a {image.source.lower()} image; use a single still image")
    if image.source == "FILE" and image.packed_file is None:
        path = os.path.normpath(bpy.path.abspath(image.filepath, library=image.library))
        if not os.path.isfile(path):
            raise ProbeError(f"Image '{image.name}': file {path} is missing on disk")
        pixels, reader = _read_exr_file(image, path)
        if pixels is None:
            pixels, reader = _read_image_pixels(image), "image.pixels"
        return ProbePixels(_radiance(pixels, image), path, file_sha256(path), reader)
    pixels = _read_image_pixels(image)
    if image.packed_file is not None:
        source, digest = f"packed:{image.name}", _sha256(bytes(image.packed_file.data))
    else:
        source, digest = f"generated:{image.name}", _sha256(pixels.tobytes())
    return ProbePixels(_radiance(pixels, image), source, digest, "image.pixels")


def _read_exr_file(image, path):
    """Pixels through OpenEXR when that gives exactly what Blender renders, else (None, None).
    An image whose pixels Blender holds already (shown in a viewport, say) is copied from
    them instead: that is faster than decoding the file again, and the same values."""
    colorspace = image.colorspace_settings
    if image.is_dirty or image.has_data or not (colorspace.is_data or colorspace.name in SCENE_LINEAR_SPACES):
        return None, None
    with open(path, "rb") as handle:
        if not handle.read(4).startswith(EXR_MAGIC):
            return None, None
    if not _openexr_importable():
        return None, None
    try:
        return read_exr(path), "OpenEXR"
    except ProbeError:  # a layout OpenEXR's reader does not take (e.g. multi-layer): Blender's reader decides
        return None, None


@functools.cache
def _openexr_importable():
    """Whether the OpenEXR wheel loads in this Blender (a build against another NumPy may not)."""
    try:
        import OpenEXR  # noqa: F401
    except Exception:  # ImportError, or whatever a binary mismatch raises while loading
        return False
    return True


def _read_image_pixels(image):
    """H x W x C float32 pixels top row first, through foreach_get (never pixels[:])."""
    width, height = image.size
    if width * height == 0:
        raise ProbeError(f"Image '{image.name}' cannot be read: Blender could not load it")
    _check_aspect(width, height, image)
    flat = np.empty(width * height * image.channels, np.float32)
    image.pixels.foreach_get(flat)
    pixels = flat.reshape(height, width, image.channels)[::-1]  # image.pixels start at the bottom row
    if image.is_float or image.colorspace_settings.is_data or image.colorspace_settings.name in SCENE_LINEAR_SPACES:
        return pixels  # Blender already converted float images to scene linear
    if image.colorspace_settings.name == "sRGB":
        return srgb_to_linear(pixels[:, :, :3])
    raise ProbeError(f"Image '{image.name}': 8-bit images in the '{image.colorspace_settings.name}' colour space "
                     "are not supported; use sRGB, a linear space or a float (EXR/HDR) image")


def _radiance(pixels, image):
    _check_aspect(pixels.shape[1], pixels.shape[0], image)
    return prepare_radiance(pixels, name=f"Image '{image.name}'")


def _check_aspect(width, height, image):
    if width != 2 * height:
        raise ProbeError(f"Image '{image.name}' is {width}x{height}: an equirectangular (lat-long) world image "
                         "must be twice as wide as it is high")


def _sha256(data):
    return hashlib.sha256(data).hexdigest()


def _probe(world, background, color, weight):
    texture, groups = color.node, color.groups
    label = f"Environment Texture '{texture.name}'"
    if color.socket.identifier != "Color":
        raise ProbeError(f"{label}: connect its Color output (not {color.socket.name}) to the Background")
    if texture.image is None:
        raise ProbeError(f"{label} has no image")
    if texture.projection != "EQUIRECTANGULAR":
        raise ProbeError(f"{label} uses the {texture.projection.replace('_', ' ').title()} projection; "
                         "only Equirectangular world images can be turned into lights")
    strength = _constant(background.inputs["Strength"], groups, f"Background '{background.name}' Strength")
    return WorldProbe(world=world, background=background, texture=texture, image=texture.image,
                      lookup_matrix=_lookup_matrix(texture, groups), strength=float(strength) * weight)


def _lookup_matrix(texture, groups):
    """Texture mapping after the chain of Mapping nodes feeding the texture's Vector."""
    mapping = texture.texture_mapping
    label = f"Environment Texture '{texture.name}' texture mapping"
    if mapping.use_min or mapping.use_max:
        raise ProbeError(f"{label} clamps the vector (Min/Max); switch clamping off")
    matrix = (vector_transform_matrix(mapping.vector_type, tuple(mapping.translation), tuple(mapping.rotation),
                                      tuple(mapping.scale), name=label)
              @ axis_mapping_matrix(mapping.mapping_x, mapping.mapping_y, mapping.mapping_z, name=label))
    vector = _source(texture.inputs["Vector"], groups)
    while vector.node is not None and vector.node.type == "MAPPING":
        node, label = vector.node, f"Mapping '{vector.node.name}'"
        location = (0.0, 0.0, 0.0)
        if node.vector_type in ("POINT", "TEXTURE"):
            location = _constant(node.inputs["Location"], vector.groups, f"{label} Location")
        matrix = matrix @ vector_transform_matrix(
            node.vector_type, location, _constant(node.inputs["Rotation"], vector.groups, f"{label} Rotation"),
            _constant(node.inputs["Scale"], vector.groups, f"{label} Scale"), name=label)
        vector = _source(node.inputs["Vector"], vector.groups)
        if vector.node is None:
            raise ProbeError(f"{label} has nothing connected to its Vector input, so the world is one flat colour; "
                             "connect a Texture Coordinate node's Generated output")
    if vector.node is None:
        if vector.socket != texture.inputs["Vector"]:
            raise ProbeError(f"Environment Texture '{texture.name}' looks up a fixed vector, so the world is one "
                             "flat colour")
        return matrix
    node = vector.node
    if node.type == "TEX_COORD" and vector.socket.identifier in DIRECTION_COORDINATES and node.object is None:
        return matrix
    raise ProbeError(f"Environment Texture '{texture.name}': its vector comes from '{node.name}' "
                     f"({node.bl_label} {vector.socket.name}); only Mapping nodes and Texture Coordinate "
                     "Generated/Object can be followed")


def _backgrounds(socket, groups, weight):
    """(Background node, groups, weight) of every Background mixed into a shader socket,
    in the order a reader scans the tree: a Mix Shader's first shader first. A Mix factor
    that is linked (a Light Path trick) gives each branch weight 1."""
    source = _source(socket, groups)
    node = source.node
    if node is None:
        return
    if node.type == "BACKGROUND":
        yield node, source.groups, weight
    elif node.type == "MIX_SHADER":
        factor_source = _source(node.inputs[0], source.groups)
        if factor_source.node is None:
            factor = min(max(float(factor_source.socket.default_value), 0.0), 1.0)
            weights = (1.0 - factor, factor)
        else:
            weights = (1.0, 1.0)
        for shader, branch_weight in zip(node.inputs[1:3], weights):
            if branch_weight > 0.0:
                yield from _backgrounds(shader, source.groups, weight * branch_weight)
    elif node.type == "ADD_SHADER":
        for shader in node.inputs[0:2]:
            yield from _backgrounds(shader, source.groups, weight)


def _constant(socket, groups, label):
    """The fixed value of an input socket (followed through reroutes, groups and Value nodes)."""
    source = _source(socket, groups)
    if source.node is None:
        value = source.socket.default_value
    elif source.node.type == "VALUE":
        value = source.node.outputs[0].default_value
    else:
        raise ProbeError(f"{label} is driven by '{source.node.name}' ({source.node.bl_label}); "
                         "only fixed values can be turned into lights")
    return float(value) if isinstance(value, float) else tuple(float(c) for c in value)


def _source(socket, groups):
    """What feeds an input socket, looking through reroutes, muted nodes and node groups."""
    while True:
        links = [link for link in socket.links if link.is_valid and not link.is_muted]
        if not links:
            return _Source(None, socket, groups)
        node, output = links[0].from_node, links[0].from_socket
        if node.mute:
            passing = [link for link in node.internal_links if link.to_socket == output]
            if not passing:
                return _Source(None, socket, groups)
            socket = passing[0].from_socket
        elif node.type == "REROUTE":
            socket = node.inputs[0]
        elif node.type == "GROUP":
            if node.node_tree is None:
                raise ProbeError(f"Group node '{node.name}' has no node group")
            group_output = next((n for n in node.node_tree.nodes if n.type == "GROUP_OUTPUT" and n.is_active_output),
                                None)
            if group_output is None:
                raise ProbeError(f"Node group '{node.node_tree.name}' has no Group Output")
            socket = _by_identifier(group_output.inputs, output.identifier)
            groups = groups + (node,)
        elif node.type == "GROUP_INPUT" and groups:
            socket = _by_identifier(groups[-1].inputs, output.identifier)
            groups = groups[:-1]
        else:
            return _Source(node, output, groups)


def _by_identifier(sockets, identifier):
    return next(socket for socket in sockets if socket.identifier == identifier)
