"""Baking a world that is no HDRI chain (a Sky Texture, a gradient, any procedural) into a lat-long map.

The lighting branch is rendered as a diffuse ray sees it: on a copy of the world whose Light Path
outputs are replaced by the diffuse-ray constants (world_probe.DIFFUSE_RAY) and whose add-on Hide
World mix is looked through, in a temporary scene with nothing but a Cycles panoramic
equirectangular camera turned so that the image centre is +X, so that its pixels follow the probe
convention (row 0 at the top, u = 0.5 - atan2(y, x) / 2 pi). The film filter is 0.01 pixel wide, so
every pixel is the world at its centre direction, as an HDRI's texel is; the world is deterministic,
so one sample gives the same pixels as many. The map is rendered in latitude strips (each its own
window of the camera), so progress can be shown and a bake cancelled between strips.

A Sky Texture's sun disc (Nishita in 4.2, Single and Multiple Scattering in 5.x) is switched off
for the map and measured apart (core.sun_disc): a window a few sun diameters wide around the sun,
rendered with the disc on and off at a resolution that puts SUN_PIXELS pixels across the disc;
its direction comes from the node's own settings, through the Mapping nodes in front of it.

Every temporary datablock and file is removed, whatever happens (an error, Esc). Bakes are
cached by the state of the lighting branch (every node's type, settings, input values and links)
and the bake settings, so a rerun on an unchanged world does not bake again.
"""

import functools
import hashlib
import math
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, replace

import bpy
import numpy as np

from ..core.mapping import rotation_comes_first, rotation_part
from ..core.pipeline import derive_world
from ..core.probe import ProbeError
from ..core.sphere import row_solid_angles
from ..core.sun_disc import sky_sun_direction, window_irradiance
from ..core.world_mix import MapSource
from .world_probe import (DIFFUSE_RAY, ValueHolder, diffuse_ray_value, fixed_value, fixed_value_holder, image_origin,
                          image_settings, lookup_stages, read_file_image, socket_source)
from .world_visibility import added_node_names

NAME = "Median Cut Lights Bake"  # the temporary scene, camera and world copies
DISC_SKY_TYPES = frozenset({"NISHITA", "SINGLE_SCATTERING", "MULTIPLE_SCATTERING"})  # Sky Textures with a sun disc
SUN_PIXELS = 48  # pixels across the sun disc in its window: within 0.1 % of a Cycles render of a plane facing it
SUN_WINDOW = 4.0  # the window's width in sun diameters
CACHE_SIZE = 4  # bakes kept
RIG_NODE_KEY = "median_cut_lights_node"  # on world nodes a rig added: "offset" (its Rotation Offset) or "coordinates"
# What a distant light cannot reproduce, by node type: the outputs refused (None: all) and why.
POSITIONAL = {
    "TEX_COORD": ({"Window", "Camera", "UV"}, "depends on the camera or the surface"),
    "NEW_GEOMETRY": (None, "depends on the point being shaded"),
    "CAMERA": (None, "depends on the camera"),
    "OBJECT_INFO": (None, "depends on the object being shaded"),
    "PARTICLE_INFO": (None, "depends on the object being shaded"),
    "HAIR_INFO": (None, "depends on the object being shaded"),
    "POINT_INFO": (None, "depends on the object being shaded"),
    "ATTRIBUTE": (None, "depends on the object being shaded"),
    "UVMAP": (None, "depends on the object being shaded"),
    "VERTEX_COLOR": (None, "depends on the object being shaded"),
    "TANGENT": (None, "depends on the object being shaded"),
    "WIREFRAME": (None, "depends on the object being shaded"),
    "AMBIENT_OCCLUSION": (None, "depends on the scene around the point being shaded"),
    "BEVEL": (None, "depends on the scene around the point being shaded"),
    "LIGHT_FALLOFF": (None, "depends on the distance a ray travels"),
}
# Node properties that only place or show a node.
UI_PROPERTIES = frozenset({"location", "location_absolute", "width", "height", "select", "show_options",
                           "show_preview", "hide", "show_texture", "color", "use_custom_color", "label", "parent",
                           "warning_propagation", "name", "dimensions"})


@dataclass(frozen=True)
class BakeSettings:
    """How a world is baked: the map's size, Cycles samples per pixel, and the strips it is rendered in."""

    width: int = 1024
    height: int = 512
    samples: int = 1
    strips: int = 8


@dataclass(frozen=True)
class BakedSun:
    """A Sky Texture's sun disc: the node, the unit world direction towards it, its irradiance at normal incidence."""

    node_name: str
    direction: np.ndarray
    irradiance_rgb: np.ndarray


@dataclass(frozen=True)
class BakedWorld:
    """A world's lighting branch as a lat-long map (H x W x 3 float32, row 0 at the top, sun discs left
    out), its suns, the seconds the bake took, the key it is cached under and whether it came from the cache."""

    radiance: np.ndarray
    suns: tuple
    seconds: float
    key: str
    cached: bool = False

    @property
    def point_lights(self):
        """(direction, irradiance RGB) of each sun, for core.pipeline.world_lights."""
        return tuple((sun.direction, sun.irradiance_rgb) for sun in self.suns)


@dataclass(frozen=True)
class _SunPlace:
    """A disc Sky Texture of the world: its node's name and tree, the direction of its sun, the disc's diameter."""

    node_name: str
    tree: object
    direction: np.ndarray
    sun_size: float


@dataclass(frozen=True)
class FollowedChain:
    """The one chain of Mapping nodes through which the world direction enters every texture of a baked
    lighting branch, and the one Background whose strength scales it all: what a rig follows, in the shape
    of a world_probe.WorldHdri. The bake is made with the chain's rotations zeroed and the strength 1, so
    it holds for every rotation and strength, and the lamps are found through ``lookup_matrix``."""

    background: object
    lookup_matrix: np.ndarray  # the chain's rotation: world direction -> the bake's direction
    strength: float
    strength_holder: ValueHolder
    stages: tuple  # the Mapping nodes' LookupStages, the textures' side first
    direction_input: object  # the socket the world direction enters the chain through
    image: object = None  # no image: the rig checks the bake's state instead
    grading: tuple = ()

    @property
    def followed_sockets(self):
        """The sockets holding what the rig follows (every stage's rotation, the strength)."""
        return [holder.struct for stage in self.stages for holder in stage.rotation_holders[:1]] + [
            self.strength_holder.struct]


_cache = {}  # key -> BakedWorld, the latest last


def bake_world(world, settings=BakeSettings(), progress=None):
    """The BakedWorld of ``world`` (from the cache where its lighting branch has not changed); ``progress``,
    where given, is called with the fraction done after each render."""
    steps = bake_steps(world, settings)
    while True:
        try:
            done = next(steps)
        except StopIteration as finished:
            return finished.value
        if progress is not None:
            progress(done)


def bake_steps(world, settings=BakeSettings()):
    """A generator that bakes ``world`` one render at a time, yielding the fraction done after each
    and returning the BakedWorld; closing it early (Esc) removes everything it made."""
    key = world_state_key(world, settings)
    if key in _cache:
        return replace(_cache[key], cached=True)
    started = time.perf_counter()
    suns = [_SunPlace(sky.name, sky.id_data, _world_sun_direction(sky, groups), sky.sun_size)
            for sky, groups in disc_skies(world)]  # read before any render: that rebuilds the nodes' sockets
    renders = settings.strips + 2 * len(suns)
    with _BakeScene(world, settings, followed_chain(world)) as bake:
        strips = []
        for index in range(settings.strips):
            strips.append(bake.strip(index))
            yield len(strips) / renders
        radiance = np.concatenate(strips)
        baked_suns = []
        for number, place in enumerate(suns):
            baked_suns.append(bake.sun(place))
            yield (settings.strips + 2 * (number + 1)) / renders
    baked_suns = tuple(sun for sun in baked_suns if np.any(sun.irradiance_rgb > 0.0))
    _check_light(world, radiance, baked_suns)
    made = BakedWorld(radiance, baked_suns, time.perf_counter() - started, key)
    _cache[key] = made
    while len(_cache) > CACHE_SIZE:
        del _cache[next(iter(_cache))]
    return made


def baked_world_map(baked, chain):
    """The core.pipeline.DerivedWorld that Create Lights cuts for BakedWorld ``baked``: its map with the suns
    as points of light, seen through the FollowedChain ``chain`` (the map was baked unturned at strength 1)
    at its strength where the world has one, else as baked."""
    if chain is None:
        return derive_world([MapSource(baked.radiance, 1.0)], point_lights=baked.point_lights)
    return derive_world([MapSource(baked.radiance, chain.strength, chain.lookup_matrix)],
                        point_lights=[(direction, chain.strength * irradiance)
                                      for direction, irradiance in baked.point_lights])


def world_state_key(world, settings=BakeSettings()):
    """sha256 of ``settings`` and every node of the world's lighting branch: type, settings, input values
    and what feeds each input (refusing what distant suns cannot light, naming the node)."""
    digest = hashlib.sha256(repr(settings).encode())
    chain = followed_chain(world)
    followed = {socket.as_pointer() for socket in chain.followed_sockets} if chain is not None else set()
    for node, groups in lighting_nodes(world):
        if node.get(RIG_NODE_KEY) == "offset":  # the rig's own turn, followed by it
            continue
        digest.update(repr((node.bl_idname, node.name, [group.name for group in groups], _rna_state(node, 3))).encode())
        for socket in node.inputs:
            source = socket_source(socket, groups)
            while source.node is not None and source.node.get(RIG_NODE_KEY) == "offset":
                source = socket_source(source.node.inputs["Vector"], source.groups)
            fed_by = (source.node.name, source.socket.identifier) if source.node is not None else None
            value = getattr(source.socket, "default_value", None) if fed_by is None else None
            if source.socket.as_pointer() in followed:
                value = "followed by the rig"
            digest.update(repr((socket.identifier, fed_by, _plain(value))).encode())
    return digest.hexdigest()


def lighting_nodes(world):
    """(node, groups) of every node whose output reaches the world's light for a diffuse ray, each once:
    through the add-on's Hide World mix, and only into the Mix Shader branches a diffuse ray takes. A node
    distant lights cannot reproduce is a ProbeError naming it; so is a world with no output."""
    tree = world.node_tree if world is not None else None
    output = tree.get_output_node("CYCLES") if tree is not None else None
    if output is None:
        name = f"World '{world.name}'" if world is not None else "The scene's world"
        raise ProbeError(f"{name} has no active World Output node: add one and connect a Background to it")
    added, seen, found = added_node_names(world), set(), []
    pending = [(output.inputs["Surface"], ())]
    while pending:
        socket, groups = pending.pop()
        source = socket_source(socket, groups)
        node = source.node
        if node is None:
            continue
        _refuse_positional(node, source.socket)
        place = (node.as_pointer(), tuple(group.as_pointer() for group in source.groups))
        if place in seen:
            continue
        seen.add(place)
        inputs = [socket for socket in node.inputs if socket.is_linked]
        if node.type == "MIX_SHADER" and node.name in added and not source.groups:  # Hide World: not the user's
            pending.append((node.inputs[2], ()))
            continue
        found.append((node, source.groups))
        if node.type == "MIX_SHADER":
            inputs = [node.inputs[0]] + _taken_shaders(node, source.groups)
        pending.extend((socket, source.groups) for socket in reversed(inputs))
    return found


def followed_chain(world):
    """The FollowedChain of ``world``'s lighting branch, or None where there is none: where a Mix or Add
    Shader mixes several shaders, several Backgrounds light it, its strength is not a fixed value, a
    texture takes the direction otherwise than through one and the same chain of Mapping nodes (a disc
    Sky Texture has no Vector input), the direction reaches any other node, or the chain's scales would not
    let its rotation be taken out of the bake (core.mapping.rotation_comes_first)."""
    try:
        nodes = lighting_nodes(world)
    except ProbeError:
        return None
    shaders = [(node, groups) for node, groups in nodes if any(output.type == "SHADER" for output in node.outputs)]
    backgrounds = [(node, groups) for node, groups in shaders if node.type == "BACKGROUND"]
    if len(backgrounds) != 1 or any(node.type != "BACKGROUND" and not (
            node.type == "MIX_SHADER" and len(_taken_shaders(node, groups)) == 1) for node, groups in shaders):
        return None
    background, background_groups = backgrounds[0]
    label = f"Background '{background.name}' Strength"
    try:
        strength = fixed_value(background.inputs["Strength"], background_groups, label)
        holder = fixed_value_holder(background.inputs["Strength"], background_groups, label)
    except ProbeError:
        return None
    chains = []
    for texture, groups in nodes:
        if not texture.type.startswith("TEX_") or texture.type == "TEX_COORD":
            continue
        vector = texture.inputs.get("Vector")
        if vector is None or not vector.enabled:
            return None
        try:
            stages, direction_input = lookup_stages(texture, groups)
        except ProbeError:
            return None
        if len(stages) < 2 or not np.allclose(stages[0].matrix, np.eye(3), rtol=0.0, atol=1e-12):
            return None
        chains.append((stages[1:], direction_input))
    if not chains:
        return None
    stages, direction_input = chains[0]
    names = [stage.node.as_pointer() for stage in stages]
    if any([stage.node.as_pointer() for stage in other] != names or entry != direction_input
           for other, entry in chains):
        return None
    feeds = {outer.node.as_pointer(): inner.node.inputs["Vector"] for inner, outer in zip(stages, stages[1:])}
    for node, groups in nodes:
        for socket in node.inputs:
            source = socket_source(socket, groups).node
            if source is None:
                continue
            if source.type == "TEX_COORD" and socket != direction_input:
                return None
            if source.as_pointer() in feeds and socket != feeds[source.as_pointer()]:
                return None
    if not rotation_comes_first([stage.scale for stage in stages]):
        return None
    lookup = rotation_part(functools.reduce(np.matmul, [stage.matrix for stage in stages]))
    return FollowedChain(background, lookup, float(strength), ValueHolder(holder, "default_value"), tuple(stages),
                         direction_input)


def disc_skies(world):
    """(Sky Texture node, groups) of each Sky Texture in the lighting branch that draws a sun disc."""
    return [(node, groups) for node, groups in lighting_nodes(world)
            if node.type == "TEX_SKY" and node.sky_type in DISC_SKY_TYPES and node.sun_disc]


def clear_cache():
    _cache.clear()


def _taken_shaders(node, groups):
    """The shader inputs of a Mix Shader that a diffuse ray takes: both where its factor is not fixed."""
    try:
        factor, _ = diffuse_ray_value(node.inputs[0], groups, f"Mix Shader '{node.name}' Fac")
    except ProbeError:
        return [node.inputs[1], node.inputs[2]]
    factor = min(max(factor, 0.0), 1.0)
    return [shader for shader, weight in zip(node.inputs[1:3], (1.0 - factor, factor)) if weight > 0.0]


def _refuse_positional(node, output):
    if node.type == "LIGHT_PATH" and output.identifier not in DIFFUSE_RAY:
        raise ProbeError(f"Light Path '{node.name}' {output.name} changes from ray to ray, which distant suns "
                         "cannot reproduce; use its Is ... Ray outputs only")
    if node.type == "TEX_COORD" and output.identifier == "Object" and node.object is not None:
        raise ProbeError(f"Texture Coordinate '{node.name}' Object with object '{node.object.name}' set depends on "
                         "where the shaded point is, which distant suns cannot reproduce; clear its Object field")
    refused, why = POSITIONAL.get(node.type, (set(), ""))
    if refused is None or output.identifier in refused:
        raise ProbeError(f"'{node.name}' ({node.bl_label} {output.name}) {why}, which distant suns cannot "
                         "reproduce; light the world without it")


def _check_light(world, radiance, suns):
    energy = float(np.einsum("i,ijc->", row_solid_angles(*radiance.shape[:2]), radiance, dtype=np.float64))
    if not suns and not energy > 0.0:
        raise ProbeError(f"World '{world.name}' is black for a diffuse ray (a Sky Texture's sun below the horizon, "
                         "say): nothing to light with")


def _rna_state(struct, depth):
    """The settings of an RNA struct, nested structs and collections (a Color Ramp's stops, a curve's
    points) down to ``depth``, as plain values; IDs by name (an image also by its settings and where its pixels
    come from, world_probe.image_origin, portably: a baked rig keeps the key in the .blend; painting on it
    changes the key once, when it first has unsaved edits)."""
    state = []
    for prop in struct.bl_rna.properties:
        name = prop.identifier
        if name == "rna_type" or name.startswith("bl_") or name in UI_PROPERTIES or name in ("inputs", "outputs",
                                                                                              "internal_links"):
            continue
        value = getattr(struct, name, None)
        if prop.type == "POINTER":
            if isinstance(value, bpy.types.Image):  # a file replaced and reloaded bakes again
                value = (value.name, value.is_dirty) + image_settings(value) + (image_origin(value, portable=True),)
            elif isinstance(value, bpy.types.ID):
                value = (value.name, getattr(value, "filepath", ""))
            elif value is not None and depth > 0:
                value = _rna_state(value, depth - 1)
            else:
                value = None
        elif prop.type == "COLLECTION":
            value = [_rna_state(item, depth - 1) for item in value] if depth > 0 else len(value)
        state.append((name, _plain(value)))
    return state


def _plain(value):
    if hasattr(value, "__len__") and not isinstance(value, (str, list, tuple)):
        return tuple(_plain(item) for item in value)
    if isinstance(value, float):
        return float(np.float32(value))
    return value


class _BakeScene:
    """The temporary scene, camera and world copies of a bake, and its folder; all gone on exit."""

    def __init__(self, world, settings, chain=None):
        self.world, self.settings, self.chain = world, settings, chain

    def __enter__(self):
        self.folder = tempfile.mkdtemp(prefix="median_cut_lights_bake_")
        self.made = []  # every datablock made, removed in reverse
        try:
            self.copy, self.copied_groups = self._lighting_copy()
            self.scene = self._new(bpy.data.scenes.new(NAME))
            camera_data = self._new(bpy.data.cameras.new(NAME))
            camera_data.type = "PANO"
            if hasattr(camera_data, "panorama_type"):
                camera_data.panorama_type = "EQUIRECTANGULAR"
            else:  # Blender before 4.0
                camera_data.cycles.panorama_type = "EQUIRECTANGULAR"
            self.camera = self._new(bpy.data.objects.new(NAME, camera_data))
            self.camera.rotation_euler = (math.pi / 2.0, 0.0, -math.pi / 2.0)  # image centre towards +X, up +Z
            self.scene.collection.objects.link(self.camera)
            self.scene.camera = self.camera
            self.scene.world = self.copy
            self._render_settings(self.scene)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *_):
        for block in reversed(self.made):
            collection = _collection_of(block)
            if block.name in collection and collection[block.name] == block:
                collection.remove(block)
        self.made.clear()
        shutil.rmtree(self.folder, ignore_errors=True)
        return False

    def strip(self, index):
        """Rows of latitude strip ``index`` (from the top) of the map."""
        settings = self.settings
        rows = _strip_rows(settings.height, settings.strips)
        top = sum(rows[:index])
        latitude_top = math.pi / 2.0 - math.pi * top / settings.height
        latitude_bottom = latitude_top - math.pi * rows[index] / settings.height
        self._set_discs(None)
        return self._render(settings.width, rows[index], (latitude_bottom, latitude_top), (-math.pi, math.pi))

    def sun(self, place):
        """The BakedSun of the Sky Texture at _SunPlace ``place``, measured in a window around its sun."""
        direction = place.direction
        latitude = math.asin(max(-1.0, min(1.0, direction[2])))
        azimuth = math.atan2(direction[1], direction[0])
        half = max(SUN_WINDOW * place.sun_size / 2.0, 1e-4)
        pixels = max(8, math.ceil(SUN_PIXELS * SUN_WINDOW))
        latitudes = (max(-math.pi / 2.0, latitude - half), min(math.pi / 2.0, latitude + half))
        longitude_half = min(math.pi, half / max(math.cos(latitude) - math.sin(half), 1e-3))
        longitudes = (-azimuth - longitude_half, -azimuth + longitude_half)  # the camera's longitude is -azimuth
        without = self._render(pixels, pixels, latitudes, longitudes)  # discs off, as for the strips: no new sky
        self._set_discs(self._copied_node(place))
        with_disc = self._render(pixels, pixels, latitudes, longitudes)
        self._set_discs(None)
        irradiance = window_irradiance(np.clip(with_disc - without, 0.0, None), latitudes, 2.0 * longitude_half)
        return BakedSun(place.node_name, direction, irradiance)

    def _render(self, width, height, latitudes, longitudes):
        camera, render = self.camera.data, self.scene.render
        camera.latitude_min, camera.latitude_max = latitudes
        camera.longitude_min, camera.longitude_max = longitudes
        render.resolution_x, render.resolution_y = width, height
        path = os.path.join(self.folder, f"render{len(os.listdir(self.folder))}.exr")
        render.filepath = path
        bpy.ops.render.render(write_still=True, scene=self.scene.name)
        image = bpy.data.images.load(path, check_existing=False)
        try:
            pixels = read_file_image(image, path)[0]
        finally:
            bpy.data.images.remove(image)
            os.remove(path)
        return np.ascontiguousarray(pixels[:, :, :3], np.float32)

    def _lighting_copy(self):
        """A copy of the world (and of its node groups) lit as a diffuse ray sees it."""
        copy = self._new(self.world.copy())
        copy.name = NAME
        if not copy.cycles_visibility.camera:  # set only where needed: its update callback tags the scene's world
            copy.cycles_visibility.camera = True
        copy.cycles["sampling_method"] = 0  # NONE: nothing samples the world as a light (no update callback)
        groups = {}
        pending = [copy.node_tree]
        while pending:
            tree = pending.pop()
            for node in tree.nodes:
                if node.type == "GROUP" and node.node_tree is not None:
                    original = node.node_tree
                    if original not in groups:
                        groups[original] = self._new(original.copy())
                        pending.append(groups[original])
                    node.node_tree = groups[original]
            _replace_light_paths(tree)
        _look_through_hide_world(copy.node_tree, added_node_names(self.world))
        if self.chain is not None:  # baked as the rig's neutral: no turn, strength 1
            for socket in self.chain.followed_sockets:
                tree = socket.id_data
                node = (copy.node_tree if tree == self.world.node_tree else groups[tree]).nodes[socket.node.name]
                copied = next(other for other in (node.outputs if socket.is_output else node.inputs)
                              if other.identifier == socket.identifier)
                copied.driver_remove("default_value")
                neutral = 1.0 if socket == self.chain.strength_holder.struct else 0.0
                copied.default_value = (neutral if isinstance(copied.default_value, float)
                                        else [neutral] * len(copied.default_value))
        return copy, groups

    def _copied_node(self, place):
        tree = self.copy.node_tree if place.tree == self.world.node_tree else self.copied_groups[place.tree]
        return tree.nodes[place.node_name]

    def _set_discs(self, lit):
        """Every disc Sky Texture of the copies off, but ``lit`` (a copied node, or None) on."""
        for tree in [self.copy.node_tree, *self.copied_groups.values()]:
            for node in tree.nodes:
                if node.type == "TEX_SKY" and node.sky_type in DISC_SKY_TYPES and node.sun_disc != (node == lit):
                    node.sun_disc = node == lit  # set only when it changes: each change computes the sky again

    def _render_settings(self, scene):
        render = scene.render
        render.engine = "CYCLES"
        render.resolution_percentage = 100
        render.use_persistent_data = True  # the sky model is computed once, not once per strip
        scene.cycles.filter_width = 0.01  # Cycles' pixel filter (render.filter_size is not Cycles')
        render.use_compositing = render.use_sequencer = False
        render.film_transparent = False
        render.image_settings.file_format = "OPEN_EXR"
        render.image_settings.color_depth = "32"
        render.image_settings.color_mode = "RGB"
        scene.cycles.samples = self.settings.samples
        scene.cycles.use_denoising = False
        scene.cycles.use_adaptive_sampling = False
        scene.cycles.seed = 0
        scene.cycles.device = "CPU"
        scene.view_settings.view_transform = "Standard"
        scene.view_settings.look = "None"
        scene.view_settings.exposure, scene.view_settings.gamma = 0.0, 1.0

    def _new(self, block):
        self.made.append(block)
        return block


def _collection_of(block):
    return {bpy.types.Scene: bpy.data.scenes, bpy.types.Object: bpy.data.objects, bpy.types.Camera: bpy.data.cameras,
            bpy.types.World: bpy.data.worlds}.get(type(block), bpy.data.node_groups)


def _strip_rows(height, strips):
    """Rows of each strip, as equal as they can be."""
    return [height // strips + (1 if k < height % strips else 0) for k in range(strips)]


def _replace_light_paths(tree):
    """Every Light Path output in ``tree`` replaced by a Value node holding what a diffuse ray sees (0 for the
    outputs that vary, which lighting_nodes has made sure feed no lighting)."""
    for node in [node for node in tree.nodes if node.type == "LIGHT_PATH"]:
        for output in node.outputs:
            targets = [link.to_socket for link in output.links if link.is_valid and not link.is_muted]
            if not targets:
                continue
            value = tree.nodes.new("ShaderNodeValue")
            value.outputs[0].default_value = DIFFUSE_RAY.get(output.identifier, 0.0)
            for target in targets:
                tree.links.new(value.outputs[0], target)


def _look_through_hide_world(tree, added):
    """The add-on's Hide World mix in ``tree`` bypassed: its second shader (the user's) goes where it went."""
    for node in [node for node in tree.nodes if node.name in added and node.type == "MIX_SHADER"]:
        shader = node.inputs[2].links[0].from_socket if node.inputs[2].is_linked else None
        for link in list(node.outputs[0].links):
            target = link.to_socket
            tree.links.remove(link)
            if shader is not None:
                tree.links.new(shader, target)


def _world_sun_direction(sky, groups):
    """Unit world direction towards a Sky Texture's sun: its settings, through the Mapping nodes in front
    where its Vector input is available (the disc sky types have none: they ignore anything linked there)."""
    lookup = np.eye(3)
    if sky.inputs[0].enabled:
        for stage in lookup_stages(sky, groups)[0]:
            lookup = lookup @ stage.matrix
    direction = np.linalg.solve(lookup, sky_sun_direction(sky.sun_elevation, sky.sun_rotation))
    return direction / np.linalg.norm(direction)
