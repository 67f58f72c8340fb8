"""The Blender side of a comparison's render: put a probe in the world, light by lamps, render to EXR.

Each render starts from a fresh load of the scene file, so whatever one variant did (lamps,
a changed world, a failed operator) cannot leak into the next.
"""

import math
import os
import time

import bpy

from ..blender.lamps import constellation_document
from ..core.output_file import replacing
from ..core.probe import ProbeError
from ..core.probe_file import native_output_silenced
from .world_bake import bake_world, baked_world_map, followed_chain, world_state_key
from .world_cache import world_pixels
from .world_probe import NotAnHdriChain, UniformWorld, WorldHdri, find_world_probe, read_file_image


class RenderFailure(Exception):
    """A variant that could not be rendered; the message goes into results.json and the page."""


def open_scene(path):
    """The scene of the .blend file at ``path``, opened afresh; RenderFailure where Blender cannot open it."""
    try:
        bpy.ops.wm.open_mainfile(filepath=path, load_ui=False)
    except RuntimeError as error:
        raise RenderFailure(f"Blender cannot open it ({blender_message(error)})") from None
    return bpy.context.scene


def blender_message(error):
    """A RuntimeError's message as Blender's operators word it, without their "Error: " prefix."""
    return str(error).strip().removeprefix("Error: ")


def check_world(scene, probe, rotation_deg):
    """RenderFailure or ProbeError unless ``probe`` (an image file, or a world of a .blend: its file and name) goes
    into the scene's world as every render puts it there, and the add-on's operator finds it lighting that
    world. Only this copy of the file changes: every render opens the file afresh."""
    put_probe(scene, probe, rotation_deg)
    try:
        find_world_probe(scene.world)
    except UniformWorld:
        if not isinstance(probe, tuple):
            raise  # the image probe does not reach the lighting: the scene's world lights with a fixed colour
        world_state_key(scene.world)
    except NotAnHdriChain:
        world_state_key(scene.world)  # a world the operator bakes: what its bake would refuse, refused now


def read_image_file(path):
    """H x W x C float32 scene-linear pixels of the image file at ``path``, row 0 at the top, read as the
    add-on reads a world's image (OpenEXR where it is installed, else Blender's own loader: all that
    Blender's own Python has); ProbeError naming the file where Blender cannot read it, the decoders' own
    messages about a damaged file silenced."""
    with native_output_silenced():
        try:
            image = bpy.data.images.load(path, check_existing=False)
        except RuntimeError as error:
            raise ProbeError(f"{path}: Blender cannot load it ({blender_message(error)})") from None
        try:
            return read_file_image(image, path)[0]
        except ProbeError:
            if not image.has_data:  # Blender could not decode the file
                raise ProbeError(f"{path}: Blender cannot read it as an image") from None
            raise
        finally:
            bpy.data.images.remove(image)


def environment_node(world):
    """The world's Environment Texture node: the one named "Probe", else the only one."""
    if world is None or world.node_tree is None:
        raise RenderFailure("the scene has no world with nodes to hold the probe")
    nodes = [node for node in world.node_tree.nodes if node.bl_idname == "ShaderNodeTexEnvironment"]
    named = [node for node in nodes if node.name == "Probe"]
    if len(named) == 1 or len(nodes) == 1:
        return (named or nodes)[0]
    raise RenderFailure(f"the world needs exactly one Environment Texture node (found {len(nodes)})")


def mapping_node(world, environment):
    """The Mapping node feeding the Environment Texture's vector, inserted when there is none."""
    tree = world.node_tree
    vector = environment.inputs["Vector"]
    if vector.is_linked and vector.links[0].from_node.bl_idname == "ShaderNodeMapping":
        return vector.links[0].from_node
    if vector.is_linked:
        raise RenderFailure("the Environment Texture's vector comes from something other than a Mapping node")
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    mapping = tree.nodes.new("ShaderNodeMapping")
    tree.links.new(coordinates.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], vector)
    return mapping


def put_probe(scene, probe, rotation_deg):
    """Light the scene with ``probe``: an image file (set_probe) or a (.blend file, world name) pair (set_world)."""
    if isinstance(probe, tuple):
        set_world(scene, *probe)
    else:
        set_probe(scene, probe, rotation_deg)


def set_probe(scene, probe_path, rotation_deg):
    """Light the world with ``probe_path`` seen through a Mapping rotation (XYZ Euler, degrees)."""
    environment = environment_node(scene.world)
    try:
        image = bpy.data.images.load(probe_path, check_existing=True)
    except RuntimeError as error:
        raise RenderFailure(f"Blender cannot load {probe_path}: {error}") from None
    if image.size[0] == 0:  # Blender "loads" unreadable files and would render them pink
        raise RenderFailure(f"Blender cannot read {probe_path} as an image")
    environment.image = image
    mapping = mapping_node(scene.world, environment)
    mapping.inputs["Rotation"].default_value = [math.radians(angle) for angle in rotation_deg]


def blend_world_names(blend_path):
    """The names of the worlds in the .blend file at ``blend_path``; RenderFailure where Blender cannot read it."""
    try:
        with bpy.data.libraries.load(blend_path) as (source, _):
            return list(source.worlds)
    except OSError as error:
        raise RenderFailure(f"Blender cannot open {blend_path} ({blender_message(error)})") from None


def set_world(scene, blend_path, world_name):
    """Light the scene with world ``world_name`` appended from ``blend_path``; RenderFailure where it is not there."""
    scene.world = appended_world(blend_path, world_name)


def world_lighting_radiance(blend_path, world_name):
    """The map (H x W x 3 float32, strength 1) that Create Lights cuts into lamps for world ``world_name`` of
    ``blend_path``, made as the operator makes it, so that the lamps' regions fall on it: its HDRIs through
    their colour nodes (and a uniform colour) where it is an HDRI chain, else its bake. Everything appended
    for it is removed again; RenderFailure, or ProbeError for a world lamps cannot light."""
    kinds = (bpy.data.worlds, bpy.data.node_groups, bpy.data.images, bpy.data.textures)
    before = {block.as_pointer() for kind in kinds for block in kind}
    try:
        world = appended_world(blend_path, world_name)
        try:
            probe = find_world_probe(world)
        except NotAnHdriChain:
            return baked_world_map(bake_world(world), followed_chain(world)).world_map.radiance
        return world_pixels(probe, WorldHdri.lighting_radiance)[1].world_map.radiance
    finally:
        bpy.data.batch_remove([block for kind in kinds for block in kind if block.as_pointer() not in before])


def appended_world(blend_path, world_name):
    """World ``world_name`` appended from ``blend_path``; RenderFailure where it is not there."""
    try:
        with bpy.data.libraries.load(blend_path, link=False) as (source, target):
            if world_name not in source.worlds:
                raise RenderFailure(f"{blend_path} has no world '{world_name}'"
                                    + (f" (it has {', '.join(repr(name) for name in source.worlds)})"
                                       if source.worlds else " (it has none)"))
            target.worlds = [world_name]
    except OSError as error:
        raise RenderFailure(f"Blender cannot open {blend_path} ({blender_message(error)})") from None
    return target.worlds[0]


def physical_sky_type():
    """This Blender's physical sky model with a sun disc: MULTIPLE_SCATTERING from 5.0, NISHITA before."""
    types = [item.identifier for item in bpy.types.ShaderNodeTexSky.bl_rna.properties["sky_type"].enum_items]
    return next(sky for sky in ("MULTIPLE_SCATTERING", "NISHITA") if sky in types)


def write_sky_worlds(path, suns):
    """Write a .blend at ``path`` holding one world per (name, elevation, rotation) of ``suns`` (degrees):
    Blender's physical Sky Texture with its sun disc, into a Background of strength 1."""
    worlds = set()
    try:
        for name, elevation, rotation in suns:
            world = bpy.data.worlds.new(name)
            worlds.add(world)
            if bpy.app.version < (5, 0, 0):
                world.use_nodes = True
            tree = world.node_tree
            tree.nodes.clear()
            sky = tree.nodes.new("ShaderNodeTexSky")
            sky.sky_type = physical_sky_type()
            sky.sun_disc = True
            sky.sun_elevation, sky.sun_rotation = math.radians(elevation), math.radians(rotation)
            background = tree.nodes.new("ShaderNodeBackground")
            output = tree.nodes.new("ShaderNodeOutputWorld")
            tree.links.new(sky.outputs["Color"], background.inputs["Color"])
            tree.links.new(background.outputs["Background"], output.inputs["Surface"])
        with replacing(path, suffix=".blend") as temporary:
            bpy.data.libraries.write(temporary, worlds, fake_user=True)
    finally:
        for world in worlds:
            bpy.data.worlds.remove(world)


def eevee_engine_id():
    """EEVEE's engine id in this Blender: BLENDER_EEVEE_NEXT in 4.2-4.x, BLENDER_EEVEE again from 5.0."""
    ids = [item.identifier for item in bpy.types.RenderSettings.bl_rna.properties["engine"].enum_items]
    return next(engine for engine in ("BLENDER_EEVEE_NEXT", "BLENDER_EEVEE") if engine in ids)


def configure_render(scene, engine, samples, resolution_percent, seed=0, threads=0):
    """Repeatable settings: fixed seed, no denoising, no adaptive sampling, float EXR output.

    ``engine`` is "CYCLES" or "EEVEE"; ``samples`` are Cycles path samples or EEVEE render samples
    (EEVEE is deterministic: it has no seed). ``threads`` fixes the render threads (a cluster worker's
    share of its machine's cores); 0 leaves the scene's own setting."""
    scene.render.engine = eevee_engine_id() if engine == "EEVEE" else engine
    scene.render.resolution_percentage = resolution_percent
    scene.eevee.taa_render_samples = samples
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.samples = samples
    cycles.seed = seed
    cycles.use_animated_seed = False
    cycles.use_denoising = False
    cycles.use_adaptive_sampling = False
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR"
    settings.color_mode = "RGB"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"
    scene.render.use_file_extension = False
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    if threads:
        scene.render.threads_mode = "FIXED"
        scene.render.threads = threads


def render_resolution(scene):
    percent = scene.render.resolution_percentage / 100.0
    return [int(scene.render.resolution_x * percent), int(scene.render.resolution_y * percent)]


def engine_settings(scene):
    """What decides a render's cost and look beyond its samples, for results.json: the engine's own
    settings and the lamps' shadow settings as the add-on left them."""
    lamps = [obj.data for obj in scene.objects if obj.type == "LIGHT"]
    if scene.render.engine == "CYCLES":
        return {"engine_id": "CYCLES", "samples": scene.cycles.samples, "use_light_tree": scene.cycles.use_light_tree,
                "max_bounces": scene.cycles.max_bounces}
    eevee, world = scene.eevee, scene.world
    return {"engine_id": scene.render.engine, "samples": eevee.taa_render_samples,
            "shadow_pool_size": eevee.shadow_pool_size, "shadow_resolution_scale": eevee.shadow_resolution_scale,
            "sun_threshold": world.sun_threshold if world else None,
            "use_sun_shadow": world.use_sun_shadow if world else None,
            "shadowed_lamps": sum(1 for lamp in lamps if lamp.use_shadow), "lamps": len(lamps),
            "shadow_maximum_resolution": sorted({round(lamp.shadow_maximum_resolution, 6) for lamp in lamps})}


def make_materials_diffuse(scene, albedo):
    """Give every object of the scene one grey Lambertian material of ``albedo`` (the --materials
    diffuse override: the median cut is made for diffuse lighting, so this judges the lamps' placement
    apart from reflections)."""
    material = bpy.data.materials.new("Median Cut Lights diffuse override")
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    nodes = material.node_tree.nodes
    nodes.clear()
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (albedo, albedo, albedo, 1.0)
    output = nodes.new("ShaderNodeOutputMaterial")
    material.node_tree.links.new(diffuse.outputs["BSDF"], output.inputs["Surface"])
    for obj in scene.objects:
        if obj.type == "MESH":
            obj.data.materials.clear()
            obj.data.materials.append(material)


def add_lamps(scene, count, method, horizon_split, shadow_softness, angle_scale, keep_glossy):
    """Run the add-on's operator on the scene's world; (seconds it took, its light-list document).

    ``angle_scale`` is None for hard shadows, which have no angle to scale."""
    options = {"count": count, "method": method, "horizon_split": horizon_split,
               "shadow_softness": shadow_softness, "keep_glossy": keep_glossy}
    if angle_scale is not None:
        options["angle_scale"] = angle_scale
    start = time.perf_counter()
    call = "median_cut_lights(" + ", ".join(f"{name}={value!r}" for name, value in options.items()) + ")"
    try:
        result = bpy.ops.world.median_cut_lights(**options)
    except RuntimeError as error:  # the operator reported an error
        raise RenderFailure(f"{call}: {str(error).strip()}") from None
    seconds = time.perf_counter() - start
    if "FINISHED" not in result:
        raise RenderFailure(f"{call} did not finish ({', '.join(result)})")
    document = constellation_document(scene)
    made = len(document["lights"]) if document else 0
    if made != count:
        raise RenderFailure(f"{call} made {made} lamps")
    return seconds, document


TEMPORARY_PREFIX = ".rendering-"


def remove_stale_renders(folder):
    """Delete half-made render files that an interrupted run left under ``folder``."""
    for parent, _, names in os.walk(folder):
        for name in names:
            if name.startswith(TEMPORARY_PREFIX):
                os.remove(os.path.join(parent, name))


def render_exr(scene, path):
    """Render the scene to a linear float EXR at ``path`` (written whole or not at all); wall seconds."""
    folder = os.path.dirname(path)
    os.makedirs(folder, exist_ok=True)
    temporary = os.path.join(folder, f"{TEMPORARY_PREFIX}{os.getpid()}.exr")
    scene.render.filepath = temporary
    start = time.perf_counter()
    try:
        bpy.ops.render.render(write_still=True)
        seconds = time.perf_counter() - start
        if not os.path.isfile(temporary):
            raise RenderFailure("Blender finished the render but wrote no image")
        os.replace(temporary, path)
    except RuntimeError as error:
        raise RenderFailure(f"render failed: {str(error).strip()}") from None
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
    return seconds
