"""Finding the HDRIs that light a world the way Cycles sees it.

From the active World Output the shader is followed through reroutes, muted nodes, node
groups and Mix/Add Shaders to every Background node, and from each one's Color, through colour
nodes with fixed settings (kept as core.color_nodes operations, evaluated on the image's pixels),
to an Environment Texture with an image or to a fixed colour. What lights the scene is what
non-camera rays see, so a Mix factor is evaluated for a diffuse ray: fixed values, Value
nodes, Light Path ray types (Is Diffuse Ray 1, Is Camera Ray 0, ...) and Math nodes of them
(a Light Path split then picks the branch lighting takes, and that choice is reported).
Along the way each Background's strength times the Mix weights, and every Mapping node and
the texture's own texture mapping (collected into the lookup matrix of the core, each with
where its rotation is stored, for the rig's drivers), are kept per HDRI. The Mix Shader that
world_visibility puts in front of the output is looked through. Anything the lights could not
reproduce is a ProbeError whose message names the node to change; a Background colour that is
no such chain is NotAnHdriChain, and world_bake bakes that world, walking its tree with the same
socket_source, fixed_value, diffuse_ray_value and lookup_stages.
"""

import functools
import hashlib
import math
import os
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Color

from ..core.color_nodes import (MATH_OPERATIONS, VECTOR_MATH_OPERATIONS, BrightContrast, Gamma,
                               HueSaturationValue, Invert, Math, MixColor, RGBCurves, VectorMath, apply_grading,
                               graded_radiance)
from ..core.mapping import axis_mapping_matrix, vector_transform_matrix
from ..core.probe import ProbeError, prepare_radiance
from ..core.probe_file import EXR_MAGIC, RADIANCE_MAGICS, file_sha256, read_exr
from ..core.radiance import HEADER_BYTES, read_header, read_radiance
from ..core.srgb import srgb_to_linear
from .world_visibility import added_node_names

# Colour-space names under which Blender's default OCIO configuration stores values unchanged
# (the scene-linear space); other spaces are read through image.pixels, which Blender converts.
SCENE_LINEAR_SPACES = frozenset({"Linear Rec.709", "Linear", "scene_linear"})
# World texture coordinates that are the view direction (with no object set).
DIRECTION_COORDINATES = frozenset({"Generated", "Object"})
# Light Path outputs as a diffuse ray that reaches the world sees them; the others (ray length,
# depths) change from ray to ray.
DIFFUSE_RAY = {"Is Camera Ray": 0.0, "Is Shadow Ray": 0.0, "Is Diffuse Ray": 1.0, "Is Glossy Ray": 0.0,
               "Is Singular Ray": 0.0, "Is Reflection Ray": 1.0, "Is Transmission Ray": 0.0,
               "Is Volume Scatter Ray": 0.0}


class NotAnHdriChain(ProbeError):
    """A Background colour that is not an Environment Texture (through colour nodes evaluated on its
    pixels) nor a fixed colour, or a strength, Mix factor or Mapping value driven by a texture: lamps
    for it need the world baked to a map first."""

    def __init__(self, message, node):
        super().__init__(message)
        self.node = node


class UniformWorld(NotAnHdriChain):
    """A world lit by fixed colours only, with no Environment Texture: its lamps come from a bake of that
    uniform light, and it cannot take an image probe (the comparison's scene world)."""


@dataclass(frozen=True)
class ValueHolder:
    """Where one number the lights depend on is stored, for drivers: component ``index`` (None
    for a single number) of the property at ``path`` of ``struct`` (a socket or a texture node)."""

    struct: object
    path: str
    index: object = None


@dataclass(frozen=True)
class LookupStage:
    """One transform between the world direction and the image lookup: a Mapping node, or the
    Environment Texture's own texture mapping (whose axis mapping is ``axis_matrix``)."""

    node: bpy.types.Node
    vector_type: str
    rotation: tuple  # XYZ Euler, radians
    scale: tuple
    axis_matrix: np.ndarray
    rotation_holders: tuple  # a ValueHolder for each of X, Y, Z
    matrix: np.ndarray  # what the stage does to a direction


@dataclass(frozen=True)
class WorldHdri:
    """One Environment Texture Background of a world."""

    background: bpy.types.Node
    texture: bpy.types.Node  # the Environment Texture
    image: bpy.types.Image
    lookup_matrix: np.ndarray  # 3 x 3, world direction -> image lookup direction
    strength: float  # Background strength times the Mix Shader weights on the way
    strength_holder: ValueHolder  # where the Background strength is stored
    stages: tuple  # the LookupStages of lookup_matrix, the texture mapping first (innermost)
    direction_input: object  # the input socket the world direction enters the stages through
    grading: tuple = ()  # core.color_nodes operations between texture and Background, the texture's first

    @property
    def described(self):
        """"'sky.exr'", or "'sky.exr' through 'Gamma', 'Mix'" for an image through colour nodes."""
        nodes = ", ".join(f"'{operation.node}'" for operation in self.grading)
        return f"'{self.image.name}'" + (f" through {nodes}" if nodes else "")

    def lighting_radiance(self, pixels):
        """The radiance this HDRI lights with: its image's ProbePixels ``pixels`` through the colour nodes on the
        way to its Background."""
        if not self.grading:
            return pixels.radiance
        return graded_radiance(pixels.radiance, self.grading, f"Image {self.described}")


@dataclass(frozen=True)
class WorldProbe:
    """Where a world's lighting comes from: one or more HDRIs plus a uniform colour."""

    world: bpy.types.World
    hdris: tuple  # WorldHdri, in the order the tree is read (a Mix Shader's first shader first)
    constant_rgb: tuple = (0.0, 0.0, 0.0)  # radiance of fixed-colour Backgrounds, strengths and weights applied
    branches: tuple = ()  # one line per Light Path split followed: which branch diffuse rays take


@dataclass(frozen=True)
class ProbePixels:
    """Validated radiance of a world image and where it came from (for the light-list JSON)."""

    radiance: np.ndarray  # H x W x 3 float32 scene-linear, row 0 at the top
    source_path: str
    sha256: str
    reader: str  # "OpenEXR", "Radiance .hdr (core)" or "image.pixels"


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
    walk = _Walk(added_node_names(world))
    hdris, constant, seen, unlit = [], np.zeros(3), [], []
    for background, groups, weight in _backgrounds(output.inputs["Surface"], (), 1.0, walk):
        label = f"Background '{background.name}'"
        strength = fixed_value(background.inputs["Strength"], groups, f"{label} Strength")
        if strength < 0.0:
            raise ProbeError(f"{label} has Strength {strength:g}: negative light cannot be turned into lamps")
        color, grading = _grading_chain(background.inputs["Color"], groups)
        if color.node is not None and color.node.type == "TEX_ENVIRONMENT":
            hdri = _hdri(background, groups, color, strength * weight, grading)
            (hdris if strength > 0.0 else unlit).append(hdri)
            continue
        if color.node is not None and color.node.type not in ("RGB", "VALUE"):
            raise NotAnHdriChain(f"{label} gets its color from '{color.node.name}' ({color.node.bl_label}); only an "
                                 "Environment Texture (through colour nodes with fixed settings) or a fixed colour "
                                 "can be turned into lights", color.node)
        rgb = apply_grading(_fixed_color(color, f"{label} Color"), grading).astype(float)
        if np.any(rgb < 0.0):
            raise ProbeError(f"{label} has a negative Color {tuple(rgb.tolist())}: negative light cannot be "
                             "turned into lamps")
        constant += strength * weight * rgb
        seen.append(f"{label} gets its color from a fixed value")
        fixed_background = background
    taken = branches_note(walk.branches)
    if hdris:
        return WorldProbe(world=world, hdris=tuple(hdris), constant_rgb=tuple(float(c) for c in constant),
                          branches=tuple(walk.branches))
    if unlit:
        raise ProbeError(f"Background '{unlit[0].background.name}' has Strength 0: the world gives no light to "
                         f"turn into lamps{taken}")
    if not seen:
        raise ProbeError(f"World '{world.name}': no Background shader is connected to the World Output{taken}")
    if not np.any(constant > 0.0):
        raise ProbeError(f"World '{world.name}' lights with a fixed colour that gives no light (black, or Strength "
                         f"0){taken}: nothing to turn into lamps")
    raise UniformWorld(f"World '{world.name}' has no Environment Texture feeding a Background{taken}: "
                       + "; ".join(seen), fixed_background)


def branches_note(branches):
    """" (lighting follows Mix Shader 'Mix': its first Shader for diffuse rays)", or "" without Light Path splits."""
    return f" (lighting follows {'; '.join(branches)})" if branches else ""


def image_settings(image):
    """An image's settings that change the pixels a render gets from it: source, file path, colour space,
    alpha mode and half-float storage."""
    colorspace = image.colorspace_settings
    return (image.source, image.filepath, colorspace.name, colorspace.is_data, image.alpha_mode,
            image.use_half_precision)


def image_origin(image, portable=False):
    """Where an image's pixels come from, cheaply (no pixel is read): ("packed", its size), ("generated", its
    settings…), ("file", path, device, inode, size, modification and status-change times), ("missing", path)
    for a file that cannot be found, or None for another source (a movie, a sequence). ``portable`` keeps of a
    file only its path as the image names it, its size and modification time, which a copy of the project on
    another machine keeps too: for keys saved in a .blend (a baked rig's record)."""
    if image.packed_file is not None:
        return ("packed", image.packed_file.size)
    if image.source == "GENERATED":
        return ("generated", image.generated_type, tuple(image.generated_color), image.generated_width,
                image.generated_height, image.use_generated_float)
    if image.source != "FILE":
        return None
    path = os.path.normpath(bpy.path.abspath(image.filepath, library=image.library))
    try:
        stat = os.stat(path)
    except OSError:
        return ("missing", image.filepath if portable else path)
    if portable:
        return ("file", image.filepath, stat.st_size, stat.st_mtime_ns)
    return ("file", path, stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns)


def read_world_image(image):
    """ProbePixels of ``image``: an EXR on disk through OpenEXR, a .hdr on disk by the core's decoder,
    anything else (packed, generated, 8-bit) through ``image.pixels`` as Blender decodes it for rendering."""
    if image.source not in ("FILE", "GENERATED"):
        raise ProbeError(f"Image '{image.name}' is a {image.source.lower()} image; use a single still image")
    if image.source == "FILE" and image.packed_file is None:
        path = os.path.normpath(bpy.path.abspath(image.filepath, library=image.library))
        if not os.path.isfile(path):
            raise ProbeError(f"Image '{image.name}': file {path} is missing on disk")
        pixels, reader = read_file_image(image, path)
        return ProbePixels(_radiance(pixels, image), path, file_sha256(path), reader)
    pixels = _read_image_pixels(image)
    if image.packed_file is not None:
        source, digest = f"packed:{image.name}", _sha256(bytes(image.packed_file.data))
    else:
        source, digest = f"generated:{image.name}", _sha256(pixels.tobytes())
    return ProbePixels(_radiance(pixels, image), source, digest, "image.pixels")


def read_file_image(image, path):
    """(H x W x C float32 pixels top row first, their reader) of ``image``, loaded from its file at
    ``path``: straight from the file where that gives exactly what Blender renders, else as Blender decodes it."""
    pixels, reader = _read_probe_file(image, path)
    if pixels is None:
        pixels, reader = _read_image_pixels(image), "image.pixels"
    return pixels, reader


def _read_probe_file(image, path):
    """Pixels from the file when that gives exactly what Blender renders, else (None, None): an EXR
    through OpenEXR, a .hdr stored top row first by the core's decoder (OpenImageIO's values bit for
    bit, as Blender reads .hdr), in a linear colour space. Faster than Blender's loader, and Blender then holds no copy
    of its own. An image whose pixels Blender holds already (shown in a viewport, say) is copied from
    them instead: that is faster than decoding the file again, and the same values."""
    colorspace = image.colorspace_settings
    if image.is_dirty or image.has_data or not (colorspace.is_data or colorspace.name in SCENE_LINEAR_SPACES):
        return None, None
    with open(path, "rb") as handle:
        magic = handle.read(10)
    if magic.startswith(RADIANCE_MAGICS) and _radiance_as_stored(path):
        reader, read = "Radiance .hdr (core)", read_radiance
    elif magic.startswith(EXR_MAGIC) and _openexr_importable():
        reader, read = "OpenEXR", read_exr
    else:
        return None, None
    try:
        return read(path), reader
    except ProbeError:  # a layout the decoder does not take (e.g. multi-layer EXR): Blender's reader decides
        return None, None


def _radiance_as_stored(path):
    """Whether a .hdr's resolution line keeps its rows top first and its columns left first (-Y H +X W):
    Blender shows every .hdr as its pixels are stored, where the core turns the others as the line says."""
    with open(path, "rb") as handle:
        head = handle.read(HEADER_BYTES)
    try:
        _, _, flip_rows, flip_columns, _ = read_header(path, head)
    except ProbeError:  # Blender's reader decides
        return False
    return not (flip_rows or flip_columns)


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


def _hdri(background, background_groups, color, strength, grading=()):
    texture, groups = color.node, color.groups
    label = f"Environment Texture '{texture.name}'"
    if color.socket.identifier != "Color":
        raise ProbeError(f"{label}: connect its Color output (not {color.socket.name}) to the Background")
    if texture.image is None:
        raise ProbeError(f"{label} has no image")
    if texture.projection != "EQUIRECTANGULAR":
        raise ProbeError(f"{label} uses the {texture.projection.replace('_', ' ').title()} projection; "
                         "only Equirectangular world images can be turned into lights")
    strength_holder = ValueHolder(fixed_value_holder(background.inputs["Strength"], background_groups,
                                                   f"Background '{background.name}' Strength"), "default_value")
    stages, direction_input = lookup_stages(texture, groups)
    return WorldHdri(background=background, texture=texture, image=texture.image,
                     lookup_matrix=functools.reduce(np.matmul, [stage.matrix for stage in stages]),
                     strength=float(strength), strength_holder=strength_holder, stages=tuple(stages),
                     direction_input=direction_input, grading=grading)


def lookup_stages(texture, groups):
    """The texture mapping, then the chain of Mapping nodes feeding the texture's Vector, and
    the input socket at the chain's far end."""
    mapping = texture.texture_mapping
    label = f"Environment Texture '{texture.name}' texture mapping"
    if mapping.use_min or mapping.use_max:
        raise ProbeError(f"{label} clamps the vector (Min/Max); switch clamping off")
    axis_matrix = axis_mapping_matrix(mapping.mapping_x, mapping.mapping_y, mapping.mapping_z, name=label)
    stages = [LookupStage(
        node=texture, vector_type=mapping.vector_type, rotation=tuple(mapping.rotation), scale=tuple(mapping.scale),
        axis_matrix=axis_matrix,
        rotation_holders=tuple(ValueHolder(texture, "texture_mapping.rotation", axis) for axis in range(3)),
        matrix=vector_transform_matrix(mapping.vector_type, tuple(mapping.translation), tuple(mapping.rotation),
                                       tuple(mapping.scale), name=label) @ axis_matrix)]
    direction_input = texture.inputs["Vector"]
    vector = socket_source(direction_input, groups)
    while vector.node is not None and vector.node.type == "MAPPING":
        node, label = vector.node, f"Mapping '{vector.node.name}'"
        location = (0.0, 0.0, 0.0)
        if node.vector_type in ("POINT", "TEXTURE"):
            location = fixed_value(node.inputs["Location"], vector.groups, f"{label} Location")
        rotation = fixed_value(node.inputs["Rotation"], vector.groups, f"{label} Rotation")
        scale = fixed_value(node.inputs["Scale"], vector.groups, f"{label} Scale")
        rotation_holder = fixed_value_holder(node.inputs["Rotation"], vector.groups, f"{label} Rotation")
        holders = tuple(ValueHolder(rotation_holder, "default_value", None if rotation_holder.type == "VALUE" else axis)
                        for axis in range(3))
        stages.append(LookupStage(
            node=node, vector_type=node.vector_type, rotation=rotation, scale=scale, axis_matrix=np.eye(3),
            rotation_holders=holders,
            matrix=vector_transform_matrix(node.vector_type, location, rotation, scale, name=label)))
        direction_input = node.inputs["Vector"]
        vector = socket_source(direction_input, vector.groups)
        if vector.node is None:
            raise ProbeError(f"{label} has nothing connected to its Vector input, so the world is one flat colour; "
                             "connect a Texture Coordinate node's Generated output")
    if vector.node is None:
        if vector.socket != texture.inputs["Vector"]:
            raise ProbeError(f"Environment Texture '{texture.name}' looks up a fixed vector, so the world is one "
                             "flat colour")
        return stages, direction_input
    node = vector.node
    if node.type == "TEX_COORD" and vector.socket.identifier in DIRECTION_COORDINATES:
        if node.object is None:
            return stages, direction_input
        raise ProbeError(f"Environment Texture '{texture.name}': its vector comes from '{node.name}' "
                         f"({node.bl_label} {vector.socket.name}) with object '{node.object.name}' set, which "
                         "moves the lookup off the world's centre; clear the node's Object field")
    raise ProbeError(f"Environment Texture '{texture.name}': its vector comes from '{node.name}' "
                     f"({node.bl_label} {vector.socket.name}); only Mapping nodes and a Texture Coordinate's "
                     "Generated output (or Object with no object set) can be followed")


@dataclass
class _Walk:
    """What a walk of the shader tree skips (this add-on's own nodes) and what it chose."""

    added_nodes: set
    branches: list = field(default_factory=list)


def _backgrounds(socket, groups, weight, walk):
    """(Background node, groups, weight) of every Background mixed into a shader socket as a
    diffuse ray sees them, in the order a reader scans the tree: a Mix Shader's first shader first."""
    source = socket_source(socket, groups)
    node = source.node
    if node is None:
        return
    if node.type == "BACKGROUND":
        yield node, source.groups, weight
    elif node.type == "MIX_SHADER" and node.name in walk.added_nodes:  # Hide World: the user's shader is second
        yield from _backgrounds(node.inputs[2], source.groups, weight, walk)
    elif node.type == "MIX_SHADER":
        factor, by_ray = diffuse_ray_value(node.inputs[0], source.groups, f"Mix Shader '{node.name}' Fac")
        factor = min(max(factor, 0.0), 1.0)
        if by_ray:
            walk.branches.append(f"Mix Shader '{node.name}': "
                                 + ("its first Shader" if factor == 0.0 else "its second Shader" if factor == 1.0
                                    else f"{1.0 - factor:g} of its first and {factor:g} of its second Shader")
                                 + " for diffuse rays")
        for shader, branch_weight in zip(node.inputs[1:3], (1.0 - factor, factor)):
            if branch_weight > 0.0:
                yield from _backgrounds(shader, source.groups, weight * branch_weight, walk)
    elif node.type == "ADD_SHADER":
        for shader in node.inputs[0:2]:
            yield from _backgrounds(shader, source.groups, weight, walk)
    else:
        raise ProbeError(f"'{node.name}' ({node.bl_label}) feeds the world's shader; only Background shaders, "
                         "joined by Mix and Add Shaders, can be turned into lights")


def diffuse_ray_value(socket, groups, label):
    """(value a diffuse ray sees at a float input, whether a Light Path decided it)."""
    source = socket_source(socket, groups)
    node = source.node
    if node is None or node.type == "VALUE":
        return fixed_value(socket, groups, label), False
    if node.type == "LIGHT_PATH":
        if source.socket.identifier not in DIFFUSE_RAY:
            raise ProbeError(f"{label} comes from Light Path '{node.name}' {source.socket.name}, which changes from "
                             "ray to ray; only its Is ... Ray outputs can be followed")
        return DIFFUSE_RAY[source.socket.identifier], True
    if node.type == "MATH" and node.operation in MATH_OPERATIONS:
        arity, function = MATH_OPERATIONS[node.operation]
        values = [diffuse_ray_value(node.inputs[k], source.groups, label) for k in range(arity)]
        value = float(function(*(v for v, _ in values)))
        if node.use_clamp:
            value = min(max(value, 0.0), 1.0)
        if not math.isfinite(value):
            raise ProbeError(f"{label}: Math '{node.name}' gives {value} for a diffuse ray")
        return float(value), any(by_ray for _, by_ray in values)
    raise NotAnHdriChain(f"{label} is driven by '{node.name}' ({node.bl_label}); only fixed values, Value nodes, "
                         "Light Path ray types and Math nodes of them can be followed", node)


def _grading_chain(socket, groups):
    """(the _Source the colour nodes feeding ``socket`` start from, their core.color_nodes operations,
    the one nearest that source first): followed through every node of GRADING_NODES by the one
    input its colour comes in through."""
    operations = []
    source = socket_source(socket, groups)
    while source.node is not None and source.node.type in GRADING_NODES:
        operation, colour_input = GRADING_NODES[source.node.type](source.node, source.socket, source.groups)
        operations.append(operation)
        source = socket_source(colour_input, source.groups)
    return source, tuple(reversed(operations))


def _fixed_color(source, label):
    """The RGB of a chain that starts from a fixed value (an unlinked input, an RGB or Value node)."""
    value = source.socket.default_value
    rgb = (float(value),) * 3 if isinstance(value, float) else tuple(float(c) for c in value)[:3]
    if not all(math.isfinite(c) for c in rgb):
        raise ProbeError(f"{label} is {rgb}: only finite numbers can be turned into lights")
    return np.asarray(rgb, np.float32)


def _parameter(node, identifier, groups):
    """The fixed value of a colour node's setting, a number from Light Path ray types (and Math of them)
    as a diffuse ray sees it; NotAnHdriChain where something else drives it (the world then has to be
    baked)."""
    socket = _by_identifier(node.inputs, identifier)
    label = f"{node.bl_label} '{node.name}' {socket.name}"
    source = socket_source(socket, groups)
    if source.node is not None and source.node.type in ("LIGHT_PATH", "MATH") and socket.type == "VALUE":
        try:
            return diffuse_ray_value(socket, groups, label)[0]
        except ProbeError:  # not ray types alone: what drives it is named below
            pass
    if source.node is not None and source.node.type not in ("VALUE", "RGB"):
        raise NotAnHdriChain(f"{label} is driven by '{source.node.name}' ({source.node.bl_label}); only colour "
                             "nodes with fixed settings can be evaluated on the HDRI's pixels", source.node)
    return fixed_value(socket, groups, label)


def _colour_input(node, identifiers, groups):
    """The one of the inputs ``identifiers`` that the image comes in through: the one not fixed (the
    first where all are). NotAnHdriChain where more than one is driven."""
    driven = [identifier for identifier in identifiers
              if (source := socket_source(_by_identifier(node.inputs, identifier), groups)).node is not None
              and source.node.type not in ("VALUE", "RGB")]
    if len(driven) > 1:
        raise NotAnHdriChain(f"{node.bl_label} '{node.name}' combines two driven inputs; only colour nodes of "
                             "one image and fixed settings can be evaluated on the HDRI's pixels", node)
    return driven[0] if driven else identifiers[0]


def _fixed_inputs(node, identifiers, colour, groups):
    """Each input's fixed value, None for the ``colour`` input."""
    return tuple(None if identifier == colour else _parameter(node, identifier, groups) for identifier in identifiers)


def _hue_saturation(node, output, groups):
    values = [_parameter(node, name, groups) for name in ("Hue", "Saturation", "Value", "Fac")]
    return HueSaturationValue(*values, node=node.name), node.inputs["Color"]


def _bright_contrast(node, output, groups):
    return (BrightContrast(_parameter(node, "Bright", groups), _parameter(node, "Contrast", groups), node=node.name),
            node.inputs["Color"])


def _gamma(node, output, groups):
    return Gamma(_parameter(node, "Gamma", groups), node=node.name), node.inputs["Color"]


def _invert(node, output, groups):
    return Invert(_parameter(node, "Fac", groups), node=node.name), node.inputs["Color"]


def _rgb_curves(node, output, groups):
    """The table Cycles bakes from the curves (intern/cycles/blender/util.h, curvemapping_color_to_array):
    RAMP_TABLE_SIZE + 1 samples over the curves' x range of each channel's curve after the combined one."""
    mapping = node.mapping
    mapping.initialize()
    curves = mapping.curves
    min_x = min(float(curve.points[0].location[0]) for curve in curves)
    max_x = max(float(curve.points[-1].location[0]) for curve in curves)
    positions = np.float32(min_x) + np.arange(CURVE_TABLE_SIZE, dtype=np.float32) / np.float32(
        CURVE_TABLE_SIZE - 1) * (np.float32(max_x) - np.float32(min_x))
    table = []
    for position in positions.tolist():
        combined = mapping.evaluate(curves[3], position)
        table.append(tuple(float(mapping.evaluate(curves[k], combined)) for k in range(3)))
    return (RGBCurves(tuple(table), min_x, max_x, mapping.extend == "EXTRAPOLATED", _parameter(node, "Fac", groups),
                      node=node.name), node.inputs["Color"])


def _mix(node, output, groups):
    if node.data_type != "RGBA":
        raise NotAnHdriChain(f"Mix '{node.name}' mixes {node.data_type.lower()} values; only a Mix of colours can "
                             "be evaluated on the HDRI's pixels", node)
    colour = _colour_input(node, ("A_Color", "B_Color"), groups)
    other = "B_Color" if colour == "A_Color" else "A_Color"
    return (MixColor(node.blend_type, _parameter(node, "Factor_Float", groups), _parameter(node, other, groups)[:3],
                     colour[0], node.clamp_factor, node.clamp_result, node=node.name),
            _by_identifier(node.inputs, colour))


def _mix_rgb(node, output, groups):
    """The legacy MixRGB: Cycles clamps its factor always (svm_node_mix)."""
    colour = _colour_input(node, ("Color1", "Color2"), groups)
    other = "Color2" if colour == "Color1" else "Color1"
    return (MixColor(node.blend_type, _parameter(node, "Fac", groups), _parameter(node, other, groups)[:3],
                     "A" if colour == "Color1" else "B", True, node.use_clamp, node=node.name),
            node.inputs[colour])


def _vector_math(node, output, groups):
    if node.operation not in VECTOR_MATH_OPERATIONS or output.identifier != "Vector":
        raise NotAnHdriChain(f"Vector Math '{node.name}' ({node.operation.replace('_', ' ').title()}, its "
                             f"{output.name} output) cannot be evaluated on the HDRI's pixels; only "
                             f"{', '.join(VECTOR_MATH_OPERATIONS)} can", node)
    count = VECTOR_MATH_OPERATIONS[node.operation][0]
    identifiers = [socket.identifier for socket in node.inputs if socket.type == "VECTOR"][:count]
    colour = _colour_input(node, identifiers, groups)
    scale = _parameter(node, "Scale", groups) if node.operation == "SCALE" else 1.0
    return (VectorMath(node.operation, _fixed_inputs(node, identifiers, colour, groups), scale, node=node.name),
            _by_identifier(node.inputs, colour))


def _math(node, output, groups):
    if node.operation not in MATH_OPERATIONS:
        raise NotAnHdriChain(f"Math '{node.name}' ({node.operation.replace('_', ' ').title()}) cannot be evaluated "
                             f"on the HDRI's pixels; only {', '.join(MATH_OPERATIONS)} can", node)
    identifiers = [socket.identifier for socket in node.inputs][:MATH_OPERATIONS[node.operation][0]]
    colour = _colour_input(node, identifiers, groups)
    feeding = socket_source(_by_identifier(node.inputs, colour), groups).socket
    return (Math(node.operation, _fixed_inputs(node, identifiers, colour, groups), node.use_clamp,
                 feeding.type if feeding.type in ("RGBA", "VECTOR") else "VALUE", _scene_linear_luminance(),
                 node=node.name),
            _by_identifier(node.inputs, colour))


def _scene_linear_luminance():
    """Cycles' rgb_to_y: the Y of each scene-linear primary in the colour management's XYZ, which
    depends on Blender's OCIO configuration."""
    return tuple(Color(primary).from_scene_linear_to_xyz_d65()[1] for primary in ((1, 0, 0), (0, 1, 0), (0, 0, 1)))


# Cycles' RAMP_TABLE_SIZE + 1: the entries of the table an RGB Curves node is baked into.
CURVE_TABLE_SIZE = 257
# The colour nodes followed between an Environment Texture and its Background: node type -> the function
# (node, its output used, groups) -> (core.color_nodes operation, the input the colour comes in through).
GRADING_NODES = {"HUE_SAT": _hue_saturation, "BRIGHTCONTRAST": _bright_contrast, "GAMMA": _gamma,
                 "INVERT": _invert, "CURVE_RGB": _rgb_curves, "MIX": _mix, "MIX_RGB": _mix_rgb,
                 "VECT_MATH": _vector_math, "MATH": _math}


def fixed_value(socket, groups, label):
    """The fixed value of an input socket (followed through reroutes, groups, Value and RGB nodes);
    a Value node feeding a vector gives it in every component, as Blender converts it. NaN and
    infinity are refused."""
    value = fixed_value_holder(socket, groups, label).default_value
    if isinstance(value, float):
        value = value if socket.type == "VALUE" else tuple(value for _ in socket.default_value)
    else:
        value = tuple(float(c) for c in value)
    if not all(math.isfinite(c) for c in (value if isinstance(value, tuple) else (value,))):
        raise ProbeError(f"{label} is {value}: only finite numbers can be turned into lights")
    return value


def fixed_value_holder(socket, groups, label):
    """The socket whose default_value is an input's fixed value: the input itself (or the group
    node's input it comes from) or a Value or RGB node's output."""
    source = socket_source(socket, groups)
    if source.node is None:
        return source.socket
    if source.node.type in ("VALUE", "RGB"):
        return source.node.outputs[0]
    raise NotAnHdriChain(f"{label} is driven by '{source.node.name}' ({source.node.bl_label}); "
                         "only fixed values can be turned into lights", source.node)


def socket_source(socket, groups):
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
