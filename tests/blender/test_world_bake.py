"""Baking worlds that are no HDRI chain: the map against the world, the Sky Texture's sun against Cycles,
the cache, clean-up, refusals, and Create Lights on a baked world."""

import glob
import json
import math
import os
import tempfile
from types import SimpleNamespace

import bpy
import numpy as np
import pytest

from addon.blender import world_bake
from addon.blender.lamps import constellation_document
from addon.blender.operators.create_lights import WORLD_OT_median_cut_lights
from addon.blender.rig import baked_world_problem, rig_status
from addon.blender.world_bake import BakeSettings, bake_steps, bake_world
from addon.core.probe import ProbeError
from addon.core.sphere import aim_quaternion, direction_from_angles, row_solid_angles
from addon.core.sun_disc import window_centroid

from tests.exr_files import write_exr

from .worlds import environment_world, generated_image, new_world

TINY = BakeSettings(width=128, height=64, samples=1, strips=2)
DISC_SKY = "NISHITA" if bpy.app.version < (5, 0, 0) else "SINGLE_SCATTERING"
SKY_TYPES = [DISC_SKY, "PREETHAM", "HOSEK_WILKIE"] + (["MULTIPLE_SCATTERING"] if bpy.app.version >= (5, 0, 0) else [])


@pytest.fixture(autouse=True)
def fresh_cache():
    world_bake.clear_cache()
    yield
    world_bake.clear_cache()


def _energy(radiance):
    return np.einsum("i,ijc->c", row_solid_angles(*radiance.shape[:2]), radiance.astype(np.float64))


def _centre_directions(height, width):
    theta = math.pi * (np.arange(height) + 0.5) / height
    phi = math.pi - 2.0 * math.pi * (np.arange(width) + 0.5) / width
    return direction_from_angles(theta[:, None], phi[None, :])


def gradient_world(scene):
    """Background Color (1 + z) / 2 of the view direction z: energy 2 pi by hand."""
    world = new_world(scene)
    tree = world.node_tree
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    separate = tree.nodes.new("ShaderNodeSeparateXYZ")
    half = tree.nodes.new("ShaderNodeMath")
    half.operation = "MULTIPLY_ADD"
    half.inputs[1].default_value = half.inputs[2].default_value = 0.5
    tree.links.new(coordinates.outputs["Generated"], separate.inputs[0])
    tree.links.new(separate.outputs["Z"], half.inputs[0])
    tree.links.new(half.outputs[0], tree.nodes["Background"].inputs["Color"])
    return world


def sky_world(scene, elevation_deg=20.0, rotation_deg=130.0, sky_type=DISC_SKY):
    world = new_world(scene, "Sky")
    tree = world.node_tree
    sky = tree.nodes.new("ShaderNodeTexSky")
    sky.sky_type = sky_type
    sky.sun_elevation, sky.sun_rotation = math.radians(elevation_deg), math.radians(rotation_deg)
    tree.links.new(sky.outputs["Color"], tree.nodes["Background"].inputs["Color"])
    return world, sky


def _datablocks():
    return {kind: sorted(block.name for block in getattr(bpy.data, kind))
            for kind in ("scenes", "objects", "cameras", "worlds", "node_groups", "images", "lights")}


def _bake_folders():
    return set(glob.glob(os.path.join(tempfile.gettempdir(), "median_cut_lights_bake_*")))


def test_baking_an_environment_world_gives_back_its_pixels(empty_file):
    """Equirectangular pixel centres are texel centres: the bake returns the image's own texels."""
    rows = np.linspace(0.0, 1.0, 64, dtype=np.float32)[:, None, None]
    columns = np.linspace(0.5, 2.0, 128, dtype=np.float32)[None, :, None]
    pixels = np.broadcast_to(rows * columns * np.array([1.0, 0.5, 0.25], np.float32), (64, 128, 3)).copy()
    environment_world(empty_file, generated_image("probe", pixels))
    baked = bake_world(empty_file.world, TINY)
    np.testing.assert_allclose(baked.radiance, pixels, atol=2e-3 * pixels.max())
    assert baked.suns == () and not baked.cached


def test_gradient_world_energy_and_pixels_by_hand(empty_file):
    baked = bake_world(gradient_world(empty_file), TINY)
    expected = (1.0 + _centre_directions(64, 128)[..., 2]) / 2.0
    np.testing.assert_allclose(baked.radiance, np.repeat(expected[..., None], 3, axis=2), atol=0.02)
    np.testing.assert_allclose(_energy(baked.radiance), 2.0 * math.pi, rtol=2e-3)


def test_light_path_split_bakes_what_diffuse_rays_see(empty_file):
    """Camera rays see black, diffuse rays the gradient: the bake is the gradient."""
    world = gradient_world(empty_file)
    tree = world.node_tree
    background = tree.nodes["Background"]
    black = tree.nodes.new("ShaderNodeBackground")
    black.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    path, mix = tree.nodes.new("ShaderNodeLightPath"), tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    tree.links.new(background.outputs[0], mix.inputs[1])
    tree.links.new(black.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    np.testing.assert_allclose(_energy(bake_world(world, TINY).radiance), 2.0 * math.pi, rtol=2e-3)


def test_mix_of_an_hdri_and_a_gradient_is_baked_whole(empty_file):
    world = gradient_world(empty_file)
    tree = world.node_tree
    gradient = tree.nodes["Background"]
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = generated_image("flat", np.full((64, 128, 3), 3.0, np.float32))
    flat = tree.nodes.new("ShaderNodeBackground")
    tree.links.new(texture.outputs["Color"], flat.inputs["Color"])
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.25
    tree.links.new(gradient.outputs[0], mix.inputs[1])
    tree.links.new(flat.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    expected = 0.75 * 2.0 * math.pi + 0.25 * 3.0 * 4.0 * math.pi
    np.testing.assert_allclose(_energy(bake_world(world, TINY).radiance), expected, rtol=2e-3)


def test_a_mix_driven_by_a_texture_is_baked_not_refused(empty_file):
    """Two flat HDRIs (radiance 1 and 5) mixed by a Noise Texture: the bake lies between them, everywhere,
    and Create Lights makes lamps of it."""
    world, _, first = environment_world(empty_file, generated_image("one", np.ones((64, 128, 3), np.float32)))
    tree = world.node_tree
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = generated_image("five", np.full((64, 128, 3), 5.0, np.float32))
    second = tree.nodes.new("ShaderNodeBackground")
    tree.links.new(texture.outputs["Color"], second.inputs["Color"])
    mix, noise = tree.nodes.new("ShaderNodeMixShader"), tree.nodes.new("ShaderNodeTexNoise")
    tree.links.new(noise.outputs["Fac"], mix.inputs["Fac"])
    tree.links.new(first.outputs[0], mix.inputs[1])
    tree.links.new(second.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    radiance = bake_world(world, TINY).radiance
    assert radiance.min() >= 1.0 - 1e-4 and radiance.max() <= 5.0 + 1e-4 and radiance.std() > 0.1
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    assert constellation_document(empty_file)["blender"]["bake"]["width"] == BakeSettings().width


def test_sun_direction_is_the_sky_texture_settings_and_the_rendered_disc(empty_file):
    """Against the node's settings (Blender's convention: rotation 0 towards +Y, turning towards +X) and
    against the disc's centroid in a brute-force window render at four times the bake's resolution."""
    world, sky = sky_world(empty_file, elevation_deg=18.0, rotation_deg=130.0)
    [sun] = bake_world(world, TINY).suns
    elevation, rotation = math.radians(18.0), math.radians(130.0)
    by_hand = [math.cos(elevation) * math.sin(rotation), math.cos(elevation) * math.cos(rotation), math.sin(elevation)]
    assert math.degrees(math.acos(min(1.0, float(np.dot(sun.direction, by_hand))))) < 0.5
    latitude, azimuth, half = elevation, math.atan2(by_hand[1], by_hand[0]), math.radians(1.0)
    window = ((latitude - half, latitude + half), (-azimuth - half / math.cos(latitude),
                                                   -azimuth + half / math.cos(latitude)))
    with world_bake._BakeScene(world, TINY) as bake:
        bake._set_discs(bake._copied_node(world_bake._SunPlace(sky.name, world.node_tree, sun.direction, 0.0)))
        disc = bake._render(384, 384, *window)
        bake._set_discs(None)
        disc = disc - bake._render(384, 384, *window)
    azimuths = (-window[1][0], -window[1][1])  # the camera's longitude is minus the azimuth
    centroid = window_centroid(np.clip(disc, 0.0, None), window[0], azimuths)
    assert math.degrees(math.acos(min(1.0, float(centroid @ sun.direction)))) < 0.5


def test_sun_energy_against_a_cycles_render_of_a_plane_facing_the_sun(empty_file):
    """A white diffuse plane facing the sun, rendered in Cycles with the disc on and off: the difference
    is albedo E / pi, E the disc's irradiance at normal incidence."""
    world, sky = sky_world(empty_file, elevation_deg=22.0, rotation_deg=40.0)
    [sun] = bake_world(world, TINY).suns
    scene = empty_file
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    plane = bpy.context.object
    material = bpy.data.materials.new("White")
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True
    material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    material.node_tree.nodes["Principled BSDF"].inputs["Roughness"].default_value = 1.0
    diffuse = material.node_tree.nodes.new("ShaderNodeBsdfDiffuse")
    diffuse.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    material.node_tree.links.new(diffuse.outputs[0], material.node_tree.nodes["Material Output"].inputs["Surface"])
    plane.data.materials.append(material)
    plane.rotation_mode = "QUATERNION"
    plane.rotation_quaternion = aim_quaternion(sun.direction)
    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.data.type, camera.data.ortho_scale = "ORTHO", 1.0
    camera.location = 3.0 * sun.direction
    camera.rotation_mode = "QUATERNION"
    camera.rotation_quaternion = aim_quaternion(sun.direction)
    scene.collection.objects.link(camera)
    scene.camera = camera
    render = scene.render
    render.engine, render.resolution_x, render.resolution_y, render.resolution_percentage = "CYCLES", 16, 16, 100
    scene.cycles.samples, scene.cycles.use_denoising, scene.cycles.max_bounces = 512, False, 0
    scene.cycles.use_adaptive_sampling = False
    render.image_settings.file_format, render.image_settings.color_depth = "OPEN_EXR", "32"
    scene.view_settings.view_transform = "Standard"
    folder = tempfile.mkdtemp()
    means = []
    for disc in (True, False):
        sky.sun_disc = disc
        render.filepath = os.path.join(folder, f"plane{int(disc)}.exr")
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(render.filepath)
        means.append(np.mean(np.array(image.pixels[:]).reshape(-1, 4)[:, :3], axis=0))
        bpy.data.images.remove(image)
    rendered = math.pi * (means[0] - means[1])
    np.testing.assert_allclose(sun.irradiance_rgb, rendered, rtol=0.01)


def test_a_sky_inside_a_node_group_bakes_as_the_same_sky_outside(empty_file):
    """The group (with a Light Path split inside it) is copied for the bake and its sun found there."""
    world, sky = sky_world(empty_file)
    outside = bake_world(world, TINY)
    group = bpy.data.node_groups.new("Sky Group", "ShaderNodeTree")
    group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
    inner = group.nodes.new("ShaderNodeTexSky")
    for name in ("sky_type", "sun_elevation", "sun_rotation"):
        setattr(inner, name, getattr(sky, name))
    path, mix = group.nodes.new("ShaderNodeLightPath"), group.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    mix.inputs["B"].default_value = (0.0, 0.0, 0.0, 1.0)  # what the camera would see
    group.links.new(path.outputs["Is Camera Ray"], mix.inputs["Factor"])
    group.links.new(inner.outputs["Color"], mix.inputs["A"])
    output = group.nodes.new("NodeGroupOutput")
    group.links.new(mix.outputs["Result"], output.inputs[0])
    node = world.node_tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    world.node_tree.nodes.remove(sky)
    world.node_tree.links.new(node.outputs[0], world.node_tree.nodes["Background"].inputs["Color"])
    before = _datablocks()
    inside = bake_world(world, TINY)
    assert _datablocks() == before
    np.testing.assert_allclose(inside.radiance, outside.radiance, rtol=1e-5, atol=1e-6)
    [sun_inside], [sun_outside] = inside.suns, outside.suns
    np.testing.assert_allclose(sun_inside.irradiance_rgb, sun_outside.irradiance_rgb, rtol=1e-5)


@pytest.mark.parametrize("sky_type", SKY_TYPES)
def test_every_sky_model_bakes(empty_file, sky_type):
    world, _ = sky_world(empty_file, sky_type=sky_type)
    baked = bake_world(world, TINY)
    assert np.all(np.isfinite(baked.radiance)) and _energy(baked.radiance).min() > 0.0
    assert len(baked.suns) == (1 if sky_type in world_bake.DISC_SKY_TYPES else 0)


def test_rerun_on_an_unchanged_world_does_not_bake(empty_file, monkeypatch):
    world, sky = sky_world(empty_file)
    renders = []
    render = world_bake._BakeScene._render
    monkeypatch.setattr(world_bake._BakeScene, "_render", lambda self, *a: renders.append(a) or render(self, *a))
    first = bake_world(world, TINY)
    made = len(renders)
    assert made == TINY.strips + 2
    again = bake_world(world, TINY)
    assert len(renders) == made and again.cached and again.key == first.key
    np.testing.assert_array_equal(again.radiance, first.radiance)
    sky.sun_elevation = math.radians(30.0)
    assert not bake_world(world, TINY).cached and len(renders) == 2 * made


def test_an_image_file_replaced_and_reloaded_bakes_again(empty_file, tmp_path):
    """A gradient mixed with an HDRI file (so the world is baked): the file rewritten with twice its radiance
    and reloaded gives a new bake with the new pixels, not the cached one of the old."""
    world = gradient_world(empty_file)
    tree = world.node_tree
    path = write_exr(tmp_path / "flat.exr", np.full((16, 32, 3), 3.0, np.float32))
    texture = tree.nodes.new("ShaderNodeTexEnvironment")
    texture.image = bpy.data.images.load(str(path))
    flat = tree.nodes.new("ShaderNodeBackground")
    tree.links.new(texture.outputs["Color"], flat.inputs["Color"])
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.25
    tree.links.new(tree.nodes["Background"].outputs[0], mix.inputs[1])
    tree.links.new(flat.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    first = bake_world(world, TINY)
    np.testing.assert_allclose(_energy(first.radiance), 0.75 * 2.0 * math.pi + 0.25 * 3.0 * 4.0 * math.pi, rtol=2e-3)
    assert bake_world(world, TINY).cached
    os.remove(path)  # a new file in its place, as an image editor saving over it makes
    write_exr(path, np.full((16, 32, 3), 6.0, np.float32))
    texture.image.reload()
    second = bake_world(world, TINY)
    assert not second.cached and second.key != first.key
    np.testing.assert_allclose(_energy(second.radiance), 0.75 * 2.0 * math.pi + 0.25 * 6.0 * 4.0 * math.pi, rtol=2e-3)


def test_nothing_is_left_behind_after_a_bake_an_error_or_a_cancel(empty_file, monkeypatch):
    world, _ = sky_world(empty_file)
    before, folders = _datablocks(), _bake_folders()
    bake_world(world, TINY)
    world_bake.clear_cache()
    steps = bake_steps(world, TINY)
    next(steps)
    steps.close()  # Esc after the first strip
    render = world_bake._BakeScene._render

    def failing(self, *arguments):
        if len(os.listdir(self.folder)) == 0 and getattr(self, "rendered", False):
            raise RuntimeError("render failed")
        self.rendered = True
        return render(self, *arguments)

    monkeypatch.setattr(world_bake._BakeScene, "_render", failing)
    with pytest.raises(RuntimeError, match="render failed"):
        bake_world(world, TINY)
    after = _datablocks()
    after["images"] = [name for name in after["images"] if name != "Render Result"]
    assert after == before and _bake_folders() == folders


@pytest.mark.parametrize("output, message", [
    ("Window", "Texture Coordinate Window"), ("Camera", "Texture Coordinate Camera")])
def test_refuses_coordinates_that_depend_on_the_camera(empty_file, output, message):
    world, sky = sky_world(empty_file, sky_type="PREETHAM")
    coordinates = world.node_tree.nodes.new("ShaderNodeTexCoord")
    world.node_tree.links.new(coordinates.outputs[output], sky.inputs["Vector"])
    with pytest.raises(ProbeError, match=f"'Texture Coordinate' \\({message}\\) depends on the camera"):
        bake_world(world, TINY)


def test_refuses_light_path_ray_length_and_object_coordinates(empty_file):
    world, sky = sky_world(empty_file, sky_type="PREETHAM")
    tree = world.node_tree
    path, math_node = tree.nodes.new("ShaderNodeLightPath"), tree.nodes.new("ShaderNodeMath")
    tree.links.new(path.outputs["Ray Length"], math_node.inputs[0])
    tree.links.new(math_node.outputs[0], tree.nodes["Background"].inputs["Strength"])
    with pytest.raises(ProbeError, match="Light Path 'Light Path' Ray Length changes from ray to ray"):
        bake_world(world, TINY)
    tree.nodes.remove(path)
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    coordinates.object = bpy.data.objects.new("Anchor", None)
    tree.links.new(coordinates.outputs["Object"], sky.inputs["Vector"])
    with pytest.raises(ProbeError, match="Object with object 'Anchor' set depends on where the shaded point is"):
        bake_world(world, TINY)


def test_camera_only_branch_may_use_window_coordinates(empty_file):
    """A backdrop only the camera sees can use anything: only the lighting branch is checked."""
    world = gradient_world(empty_file)
    tree = world.node_tree
    backdrop = tree.nodes.new("ShaderNodeBackground")
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coordinates.outputs["Window"], backdrop.inputs["Color"])
    path, mix = tree.nodes.new("ShaderNodeLightPath"), tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    tree.links.new(tree.nodes["Background"].outputs[0], mix.inputs[1])
    tree.links.new(backdrop.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    np.testing.assert_allclose(_energy(bake_world(world, TINY).radiance), 2.0 * math.pi, rtol=2e-3)


def test_a_world_with_no_output_and_a_night_sky_are_refused(empty_file):
    world, _ = sky_world(empty_file, elevation_deg=-30.0)
    with pytest.raises(ProbeError, match="nothing to light with"):
        bake_world(world, TINY)
    world.node_tree.nodes.remove(world.node_tree.nodes["World Output"])
    with pytest.raises(ProbeError, match="World 'Sky' has no active World Output node"):
        bake_world(world, TINY)


@pytest.mark.parametrize("color, strength", [((0.5, 0.2, 0.1), 3.0), ((1.0, 1.0, 1.0), 1e-3), ((0.02, 0.9, 0.4), 2e4)])
def test_a_world_of_one_fixed_colour_becomes_lamps_of_its_energy(empty_file, color, strength):
    """Blender's default world is a Background of a fixed colour: a uniform sky, which lights every normal
    with pi c s and holds 4 pi c s in all, so that is the lamps' total (the comparison still refuses such a
    scene world for an image probe: tests/compare/test_options.py)."""
    world = new_world(empty_file)
    background = world.node_tree.nodes["Background"]
    background.inputs["Color"].default_value = (*color, 1.0)
    background.inputs["Strength"].default_value = strength
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    document = constellation_document(empty_file)
    np.testing.assert_allclose(document["total_rgb"], 4.0 * math.pi * strength * np.asarray(color), rtol=1e-5)
    assert len(document["lights"]) == 8 and document["blender"]["bake"]["width"] == BakeSettings().width


@pytest.mark.parametrize("color, strength", [((0.0, 0.0, 0.0), 1.0), ((0.5, 0.5, 0.5), 0.0)])
def test_a_world_of_one_fixed_colour_that_gives_no_light_is_refused_in_one_line(empty_file, color, strength):
    world = new_world(empty_file)
    background = world.node_tree.nodes["Background"]
    background.inputs["Color"].default_value = (*color, 1.0)
    background.inputs["Strength"].default_value = strength
    with pytest.raises(RuntimeError, match="World 'World' lights with a fixed colour that gives no light \\(black, "
                                           "or Strength 0\\): nothing to turn into lamps"):
        bpy.ops.world.median_cut_lights(count=4)
    assert not bpy.data.objects and not bpy.data.collections


def test_an_environment_texture_that_feeds_no_background_is_named_in_a_warning(empty_file, capfd):
    world, _, _ = environment_world(empty_file, generated_image("sky", np.ones((8, 16, 3), np.float32)))
    world.node_tree.links.remove(world.node_tree.nodes["Background"].inputs["Color"].links[0])
    capfd.readouterr()
    assert bpy.ops.world.median_cut_lights(count=4) == {"FINISHED"}
    assert ("World 'World' lights with a fixed colour only: its Environment Texture 'Environment Texture' feeds no "
            "Background, so these lamps are of that colour") in capfd.readouterr().out
    capfd.readouterr()
    new_world(empty_file)
    assert bpy.ops.world.median_cut_lights(count=4) == {"FINISHED"}
    assert "feeds no Background" not in capfd.readouterr().out  # a world of a fixed colour and nothing else


def test_create_lights_on_a_sky_and_the_panel_state(empty_file, tmp_path):
    world, sky = sky_world(empty_file, elevation_deg=20.0, rotation_deg=30.0)
    assert bpy.ops.world.median_cut_lights(count=16) == {"FINISHED"}
    document = constellation_document(empty_file)
    bake = document["blender"]["bake"]
    assert bake["width"] == BakeSettings().width and bake["seconds"] > 0.0 and not bake["cached"]
    [sun] = bake["suns"]
    total = sum(light["rgb"][1] for light in document["lights"])
    baked = world_bake._cache[bake["state"]]
    assert total == pytest.approx(_energy(baked.radiance)[1] + sun["irradiance_rgb"][1], rel=1e-4)
    brightest = max(document["lights"], key=lambda light: light["strength"])
    assert math.degrees(math.acos(min(1.0, float(np.dot(brightest["direction"], sun["direction"]))))) < 1.0
    assert baked_world_problem(empty_file) == ""
    assert empty_file.cycles.use_light_tree  # Automatic: the sun holds most of the light (core.light_sampling)
    assert world.cycles.sampling_method == "NONE"  # hidden: Cycles aims no light samples at the hidden sky's sun
    assert bpy.ops.world.median_cut_lights(count=16) == {"FINISHED"}
    assert constellation_document(empty_file)["blender"]["bake"]["cached"]
    sky.sun_elevation = math.radians(25.0)
    assert "has changed since it was baked" in baked_world_problem(empty_file)
    assert bpy.ops.world.median_cut_lights_update() == {"FINISHED"}
    assert baked_world_problem(empty_file) == ""
    assert not constellation_document(empty_file)["blender"]["bake"]["cached"]
    exported = tmp_path / "sky.json"
    assert bpy.ops.world.median_cut_lights_export(filepath=str(exported)) == {"FINISHED"}
    lights = json.loads(exported.read_text())["lights"]
    np.testing.assert_allclose([light["direction"] for light in lights],
                               [light["direction"] for light in constellation_document(empty_file)["lights"]],
                               atol=1e-6)
    assert bpy.ops.world.median_cut_lights_clear() == {"FINISHED"}
    assert world.cycles.sampling_method == "AUTOMATIC" and not world.cycles.is_property_set("sampling_method")


class _WindowManager:
    """What the operator's modal bake asks of the window manager, recorded."""

    def __init__(self):
        self.progress, self.calls = [], []

    def progress_update(self, value):
        self.progress.append(value)

    def progress_end(self):
        self.calls.append("progress_end")

    def event_timer_remove(self, timer):
        self.calls.append(("timer_remove", timer))


def _modal_operator(world):
    """Create Lights' modal handler as invoke leaves it, with a recorded window manager and report."""
    operator_class = WORLD_OT_median_cut_lights
    state = SimpleNamespace(_steps=bake_steps(world, TINY), _timer="timer", reports=[], executed=[])
    state.report = lambda kind, message: state.reports.append((kind, message))
    state.execute = lambda context: state.executed.append(context) or {"FINISHED"}
    state._end_bake = lambda context: operator_class._end_bake(state, context)
    context = SimpleNamespace(window_manager=_WindowManager())
    return (lambda event: operator_class.modal(state, context, SimpleNamespace(type=event))), state, context


def test_modal_bake_shows_progress_and_esc_leaves_nothing(empty_file):
    world, _ = sky_world(empty_file)
    before, folders = _datablocks(), _bake_folders()
    modal, state, context = _modal_operator(world)
    assert modal("MOUSEMOVE") == {"RUNNING_MODAL"} and context.window_manager.progress == []
    assert modal("TIMER") == {"RUNNING_MODAL"} and context.window_manager.progress == [1.0 / (TINY.strips + 2)]
    assert modal("ESC") == {"CANCELLED"}
    assert context.window_manager.calls == [("timer_remove", "timer"), "progress_end"]
    assert state.executed == [] and "cancelled" in state.reports[0][1]
    after = _datablocks()
    after["images"] = [name for name in after["images"] if name != "Render Result"]
    assert after == before and _bake_folders() == folders and world_bake._cache == {}


def test_modal_bake_runs_create_lights_when_done(empty_file):
    world, _ = sky_world(empty_file)
    modal, state, context = _modal_operator(world)
    while not state.executed:
        assert modal("TIMER") in ({"RUNNING_MODAL"}, {"FINISHED"})
    assert context.window_manager.progress[-1] == 1.0 and len(world_bake._cache) == 1


def test_an_hdri_rig_whose_world_becomes_a_sky_asks_for_update(empty_file):
    world, texture, background = environment_world(empty_file, generated_image("grey", np.ones((16, 32, 3),
                                                                                                np.float32)))
    assert bpy.ops.world.median_cut_lights(count=4) == {"FINISHED"}
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    world.node_tree.links.new(sky.outputs["Color"], background.inputs["Color"])
    assert rig_status(empty_file).problem == ("World 'World' is no longer an HDRI the rig can follow (Sky Texture): "
                                              "click Update Lights to bake it into lamps")
    assert bpy.ops.world.median_cut_lights_update() == {"FINISHED"}
    assert rig_status(empty_file) is None and constellation_document(empty_file)["blender"]["bake"]["suns"]
