"""The Create / Clear / Export operators on real probes: lamps, world restore, JSON, errors."""

import json
import os

import bpy
import numpy as np
import pytest
from mathutils import Euler, Vector

from addon.blender.lamps import COLLECTION_NAME, LAMP_KEY, constellation_document


from addon.blender.lamps import COLLECTION_NAME, DOCUMENT_KEY, LAMP_KEY
from addon.blender.operators import WORLD_OT_median_cut_lights, WORLD_OT_median_cut_lights_clear
from addon.blender.preview import PREVIEW_IMAGE
from addon.blender.rig import OFFSET_NODE, RIG_NAME
from addon.core.extract import extract_lights
from addon.core.irradiance import ProbeIrradiance, irradiance_error
from addon.core.light_list import light_set_from_document, read_light_list
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from addon.core.sphere import euler_xyz_matrix, pixel_direction
from addon.core.world_mix import energy

from tests.exr_files import write_exr

from .worlds import (add_environment_background, add_mapping, environment_world, generated_image, join_shaders,
                     world_tree_snapshot)


def core_lights(path, count, strength=1.0):
    """The LightSet the core computes for a probe file, independently of Blender."""
    return extract_lights(prepare_radiance(read_probe_pixels(path)), count, strength_scale=strength)


def lamps(scene):
    collection = bpy.data.collections[COLLECTION_NAME]
    assert collection.name in scene.collection.children
    return sorted((obj for obj in collection.objects if LAMP_KEY in obj), key=lambda obj: obj[LAMP_KEY])


def scene_state(scene):
    """What an operator that fails must leave unchanged."""
    return {"objects": sorted(o.name for o in bpy.data.objects), "lights": len(bpy.data.lights),
            "collections": sorted(c.name for c in bpy.data.collections),
            "images": sorted(i.name for i in bpy.data.images),
            "world": world_tree_snapshot(scene.world) if scene.world and scene.world.node_tree else None}


def test_lamps_reproduce_the_core_lights(empty_file, bundled_probe):
    path = bundled_probe("forest.exr")
    environment_world(empty_file, path, strength=1.5)
    assert bpy.ops.world.median_cut_lights(count=64) == {"FINISHED"}
    expected = core_lights(path, 64, strength=1.5)
    made = lamps(empty_file)
    assert [lamp.name for lamp in made] == [f"Median Cut Light {i:02d}" for i in range(64)]
    total = np.zeros(3)
    for lamp, light in zip(made, expected.lights):
        assert lamp.data.type == "SUN" and lamp.data.angle == 0.0
        assert lamp.data.energy == pytest.approx(light.strength, rel=1e-6)
        total += lamp.data.energy * np.array(lamp.data.color)
        minus_z = lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, -1.0))
        np.testing.assert_allclose(minus_z, -np.array(light.direction), atol=1e-6)
    pixels = prepare_radiance(read_probe_pixels(path)).astype(np.float64)
    height, width = pixels.shape[:2]
    solid_angle = (2 * np.pi / width) * (np.pi / height) * np.sin(np.pi * (np.arange(height) + 0.5) / height)
    np.testing.assert_allclose(total, 1.5 * (pixels * solid_angle[:, None, None]).sum(axis=(0, 1)), rtol=1e-5)


def lamp_direction(lamp):
    """The direction toward the light: a sun shines along its -Z axis."""
    return np.array(lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))


def blender_rotation(degrees):
    """Blender's own matrix of an XYZ Euler rotation."""
    return np.array(Euler(np.radians(degrees), "XYZ").to_matrix())


def pixel_centre_direction(row, column, height, width):
    """Where pixel (row from the top, column) looks in the image: Cycles' u = (j + 1/2) / W,
    v = 1 - (i + 1/2) / H, azimuth pi - 2 pi u, elevation pi (v - 1/2)."""
    azimuth = np.pi - 2 * np.pi * (column + 0.5) / width
    elevation = np.pi * (0.5 - (row + 0.5) / height)
    return np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])


def test_mapping_rotation_turns_the_lamps(empty_file, bundled_probe):
    world, texture, _ = environment_world(empty_file, bundled_probe("city.exr"))
    bpy.ops.world.median_cut_lights(count=16)
    plain = [lamp_direction(lamp) for lamp in lamps(empty_file)]
    rotation = (20.0, -35.0, 110.0)
    add_mapping(world, texture, rotation=np.radians(rotation))
    bpy.ops.world.median_cut_lights(count=16)
    to_world = np.linalg.inv(blender_rotation(rotation))  # lookup = R world, so world = R^-1 lookup
    for lamp, direction in zip(lamps(empty_file), plain):
        np.testing.assert_allclose(lamp_direction(lamp), to_world @ direction, atol=1e-5)


@pytest.mark.parametrize("rotation", [(0.0, 0.0, 0.0), (25.0, -40.0, 70.0), (-110.0, 65.0, 15.0)])
def test_lamps_point_at_their_bright_pixels(empty_file, rotation):
    """Two equal pixels, one in each half of a black 16 x 32 probe: two lamps, each aimed at its
    pixel through the Mapping rotation, each as strong as its pixel's Y * dw times the Background
    strength, all worked out here from the pixels' rows and columns."""
    height, width, strength = 16, 32, 2.0
    pixels = {(5, 6): (4.0, 3.0, 2.0), (5, 25): (4.0, 3.0, 2.0)}
    rgb = np.zeros((height, width, 3), np.float32)
    for (row, column), value in pixels.items():
        rgb[row, column] = value
    world, texture, _ = environment_world(empty_file, generated_image("two pixels", rgb), strength=strength)
    add_mapping(world, texture, rotation=np.radians(rotation))
    bpy.ops.world.median_cut_lights(count=2)
    to_world = np.linalg.inv(blender_rotation(rotation))
    made = lamps(empty_file)
    for lamp, ((row, column), value) in zip(made, sorted(pixels.items(), key=lambda item: item[0][1])):
        np.testing.assert_allclose(lamp_direction(lamp), to_world @ pixel_centre_direction(row, column, height, width),
                                   atol=1e-6)
        solid_angle = (2 * np.pi / width) * (np.pi / height) * np.cos(np.pi * (0.5 - (row + 0.5) / height))
        luminance = 0.2126 * value[0] + 0.7152 * value[1] + 0.0722 * value[2]
        assert lamp.data.energy == pytest.approx(strength * luminance * solid_angle, rel=1e-6)


def test_region_shadows_use_the_region_angle(empty_file, bundled_probe):
    """A region sun's angle is angle_scale times the angular diameter 2 acos(1 - omega / 2 pi) of a
    cone of its region's solid angle, omega = sum over the region's pixels of (2 pi / W)(pi / H) sin theta."""
    environment_world(empty_file, bundled_probe("studio.exr"))
    bpy.ops.world.median_cut_lights(count=8, shadow_softness="region", angle_scale=0.5)
    document = json.loads(bpy.data.collections[COLLECTION_NAME][DOCUMENT_KEY])
    width, height = document["source"]["width"], document["source"]["height"]
    for lamp, light in zip(lamps(empty_file), document["lights"]):
        x0, y0, x1, y1 = light["region"]
        theta = np.pi * (np.arange(y0, y1) + 0.5) / height
        omega = (x1 - x0) * (2 * np.pi / width) * (np.pi / height) * np.sin(theta).sum()
        assert lamp.data.angle == pytest.approx(min(0.5 * 2 * np.arccos(1 - omega / (2 * np.pi)), np.pi), rel=1e-6)
    assert len({round(lamp.data.angle, 6) for lamp in lamps(empty_file)}) > 1  # regions differ in size


def test_rerun_replaces_the_constellation_and_keeps_user_lights(empty_file, bundled_probe):
    environment_world(empty_file, bundled_probe("forest.exr"))
    user_lamp = bpy.data.objects.new("Key Light", bpy.data.lights.new("Key Light", "POINT"))
    empty_file.collection.objects.link(user_lamp)
    bpy.ops.world.median_cut_lights(count=32)
    bpy.ops.world.median_cut_lights(count=5)
    assert len(lamps(empty_file)) == 5
    assert sorted(bpy.data.lights.keys()) == sorted(["Key Light"] + [f"Median Cut Light {i}" for i in range(5)])
    assert sum(obj.type == "LIGHT" for obj in bpy.data.objects) == 6 and len(bpy.data.collections) == 1
    assert [obj.name for obj in bpy.data.objects if obj.type == "EMPTY"].count(RIG_NAME) == 1
    bpy.ops.world.median_cut_lights_clear()
    assert [o.name for o in bpy.data.objects] == ["Key Light"] and bpy.data.lights.keys() == ["Key Light"]
    assert len(bpy.data.collections) == 0


@pytest.mark.parametrize("keep_glossy", [False, True])
def test_world_lighting_is_hidden_then_restored_exactly(empty_file, bundled_probe, keep_glossy):
    world, _, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=4, keep_glossy=keep_glossy)
    tree = world.node_tree
    mix = tree.nodes["World Output"].inputs["Surface"].links[0].from_node
    assert mix.type == "MIX_SHADER" and not mix.inputs[1].is_linked  # no light for non-camera rays
    assert mix.inputs[2].links[0].from_node.name == "Background"
    factor = mix.inputs["Fac"].links[0].from_node
    visibility = world.cycles_visibility
    if keep_glossy:  # 1 - Is Diffuse Ray, and Cycles' diffuse and volume rays do not see the world
        assert factor.operation == "SUBTRACT" and factor.inputs[0].default_value == 1.0
        assert factor.inputs[1].links[0].from_socket.name == "Is Diffuse Ray"
        assert (visibility.camera, visibility.glossy, visibility.diffuse, visibility.scatter) == (True, True, False,
                                                                                                  False)
    else:
        assert mix.inputs["Fac"].links[0].from_socket.name == "Is Camera Ray"
        assert visibility.diffuse and visibility.scatter
    bpy.ops.world.median_cut_lights(count=4, keep_glossy=not keep_glossy)  # a re-run changes nodes, not the record
    bpy.ops.world.median_cut_lights_clear()
    assert world_tree_snapshot(world) == before


def test_swapped_world_gets_its_lighting_back(empty_file, bundled_probe):
    first, _, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    before = world_tree_snapshot(first)
    bpy.ops.world.median_cut_lights(count=4)
    second, _, _ = environment_world(empty_file, bundled_probe("city.exr"))  # now the scene's world
    bpy.ops.world.median_cut_lights_clear()
    assert world_tree_snapshot(first) == before
    bpy.ops.world.median_cut_lights(count=4)
    empty_file.world = first
    bpy.ops.world.median_cut_lights(count=4)  # made from the first world again: the second is restored
    assert "median_cut_lights_world" not in second and "median_cut_lights_world" in first


def test_world_keeps_its_lighting_when_asked(empty_file, bundled_probe):
    world, _, background = environment_world(empty_file, bundled_probe("forest.exr"))
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=4, hide_world_lighting=False)
    assert world.node_tree.nodes["World Output"].inputs["Surface"].links[0].from_node == background
    added = set(world_tree_snapshot(world)["nodes"]) - set(before["nodes"])
    assert added == {OFFSET_NODE, "Texture Coordinate"}  # only the rig's Rotation Offset, fed the view direction
    bpy.ops.world.median_cut_lights_clear()
    assert world_tree_snapshot(world) == before


def test_export_writes_the_light_list(empty_file, bundled_probe, tmp_path):
    path = bundled_probe("forest.exr")
    environment_world(empty_file, path)
    bpy.ops.world.median_cut_lights(count=16)
    target = tmp_path / "lights.json"
    assert bpy.ops.world.median_cut_lights_export(filepath=str(target)) == {"FINISHED"}
    document = read_light_list(target)
    expected = core_lights(path, 16)
    assert document["count"] == 16 and document["source"]["path"] == os.path.normpath(path)
    assert document["blender"]["reader"] == "OpenEXR"
    # the lamps as they are: Blender keeps their energies and rotations in single precision
    np.testing.assert_allclose(document["total_rgb"], expected.total_rgb, rtol=1e-6)
    np.testing.assert_allclose([light["direction"] for light in document["lights"]],
                               [light.direction for light in expected.lights], atol=1e-6)


def test_variance_method_and_irradiance_error_reach_the_export(empty_file, bundled_probe, tmp_path):
    path = bundled_probe("forest.exr")
    environment_world(empty_file, path)
    errors = {}
    for method, core_method in (("median-cut", "median-cut"), ("variance", "variance")):
        assert bpy.ops.world.median_cut_lights(count=32, method=method) == {"FINISHED"}
        target = tmp_path / f"{method}.json"
        bpy.ops.world.median_cut_lights_export(filepath=str(target))
        document = read_light_list(target)
        expected = extract_lights(prepare_radiance(read_probe_pixels(path)), 32, method=core_method)
        assert document["method"] == core_method
        np.testing.assert_allclose([light["region"] for light in document["lights"]],
                                   [light.region for light in expected.lights])
        errors[method] = document["irradiance_error"]
        probe = ProbeIrradiance(prepare_radiance(read_probe_pixels(path)))
        # the export holds the lamps as Blender does, in single precision: 1e-6 of the error
        assert errors[method] == pytest.approx(irradiance_error(probe, light_set_from_document(document)), rel=1e-5)
    assert errors["variance"]["rms"] < errors["median-cut"]["rms"]


def test_export_errors_leave_no_file(empty_file, bundled_probe, tmp_path):
    with pytest.raises(RuntimeError, match="no Median Cut Lights to export"):
        bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "none.json"))
    environment_world(empty_file, bundled_probe("forest.exr"))
    bpy.ops.world.median_cut_lights(count=4)
    with pytest.raises(RuntimeError, match=r"no_such_folder.lights.json: folder .*no_such_folder does not exist"):
        bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "no_such_folder" / "lights.json"))
    assert list(tmp_path.iterdir()) == []


def test_region_preview_image(empty_file, bundled_probe):
    environment_world(empty_file, bundled_probe("forest.exr"))
    bpy.ops.world.median_cut_lights(count=8, preview=True)
    preview = bpy.data.images[PREVIEW_IMAGE]
    assert tuple(preview.size) == (1024, 512)
    pixels = np.empty(1024 * 512 * 4, np.float32)
    preview.pixels.foreach_get(pixels)
    assert pixels.reshape(-1, 4)[:, :3].std() > 0.05  # a picture, not a blank
    bpy.ops.world.median_cut_lights(count=4, preview=True)
    assert len(bpy.data.images) == 2  # the probe and one preview, reused


def lamp_total(scene):
    return np.sum([np.array(lamp.data.color) * lamp.data.energy for lamp in lamps(scene)], axis=0)


def two_hdri_world(scene):
    """Mix Shader (factor 0.25) of a random 32 x 64 HDRI and a 16 x 32 one, dim but for one bright pixel,
    seen through a 90 degree Mapping turn about Z at strength 2; the pixels of both."""
    sky = np.random.default_rng(5).random((32, 64, 3), dtype=np.float32)
    spot = np.full((16, 32, 3), 0.01, np.float32)
    spot[5, 10] = (800.0, 700.0, 600.0)
    world, _, first = environment_world(scene, generated_image("sky", sky))
    texture, second = add_environment_background(world, generated_image("spot", spot), strength=2.0)
    add_mapping(world, texture, rotation=(0.0, 0.0, np.pi / 2))
    mix = join_shaders(world, first, second, factor=0.25)
    return world, mix, sky, spot


def test_two_hdris_become_one_constellation_of_their_weighted_light(empty_file):
    world, _, sky, spot = two_hdri_world(empty_file)
    assert bpy.ops.world.median_cut_lights(count=16) == {"FINISHED"}
    np.testing.assert_allclose(lamp_total(empty_file), 0.75 * energy(sky) + 0.25 * 2.0 * energy(spot), rtol=1e-4)
    brightest = max(lamps(empty_file), key=lambda lamp: lamp.data.energy)
    toward = np.array(brightest.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))
    expected = euler_xyz_matrix((0.0, 0.0, 90.0)).T @ pixel_direction(10.5, 5.5, 32, 16)  # R^-1 (image direction)
    # within half of the spot's 11 degree pixel, which Linear interpolation spreads over its neighbours
    assert toward @ expected > np.cos(np.radians(5.6))
    document = constellation_document(empty_file)
    assert document["source"]["width"] == 64 and document["blender"]["image"] == "sky"
    assert [(s["image"], s["weight"]) for s in document["blender"]["sources"]] == [("sky", 0.75), ("spot", 0.5)]


def test_a_light_path_split_is_lit_by_its_diffuse_branch_and_says_so(empty_file, capfd):
    world, mix, sky, _ = two_hdri_world(empty_file)
    light_path = world.node_tree.nodes.new("ShaderNodeLightPath")
    world.node_tree.links.new(light_path.outputs["Is Camera Ray"], mix.inputs["Fac"])
    capfd.readouterr()
    bpy.ops.world.median_cut_lights(count=8)
    report = capfd.readouterr().out
    assert "Created 8 lights from 'sky' (lighting follows Mix Shader 'Mix Shader': its first Shader for diffuse " \
           "rays)" in report
    np.testing.assert_allclose(lamp_total(empty_file), energy(sky), rtol=1e-5)
    assert constellation_document(empty_file)["blender"]["light_path"] == [
        "Mix Shader 'Mix Shader': its first Shader for diffuse rays"]


def test_an_artists_world_is_restored_exactly_and_reruns_give_the_same_lamps(empty_file):
    world, mix, _, _ = two_hdri_world(empty_file)
    light_path = world.node_tree.nodes.new("ShaderNodeLightPath")
    world.node_tree.links.new(light_path.outputs["Is Diffuse Ray"], mix.inputs["Fac"])
    plain = world.node_tree.nodes.new("ShaderNodeBackground")
    plain.inputs["Color"].default_value = (0.1, 0.2, 0.3, 1.0)
    join_shaders(world, mix, plain, "ShaderNodeAddShader")
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=8)
    first_total = lamp_total(empty_file)
    bpy.ops.world.median_cut_lights(count=8, keep_glossy=True)  # read through the world's own Hide World mix
    np.testing.assert_allclose(lamp_total(empty_file), first_total, rtol=1e-6)
    bpy.ops.world.median_cut_lights_clear()
    assert world_tree_snapshot(world) == before


def _nan_strength(scene, tmp_path):
    environment_world(scene, generated_image("grey", np.ones((16, 32, 3), np.float32)), strength=float("nan"))


def _nan_mapping_rotation(scene, tmp_path):
    world, texture, _ = environment_world(scene, generated_image("grey", np.ones((16, 32, 3), np.float32)))
    add_mapping(world, texture, rotation=(0.0, float("nan"), 0.0))


def _black(scene, tmp_path):
    environment_world(scene, generated_image("black", np.zeros((16, 32, 3), np.float32)))


def _zero_strength(scene, tmp_path):
    environment_world(scene, generated_image("grey", np.ones((16, 32, 3), np.float32)), strength=0.0)


def _missing_file(scene, tmp_path):
    path = write_exr(tmp_path / "probe.exr", np.ones((16, 32, 3)))
    environment_world(scene, path)
    os.unlink(path)


def _square(scene, tmp_path):
    environment_world(scene, write_exr(tmp_path / "probe.exr", np.ones((16, 16, 3))))


def _small_probe(scene, tmp_path):
    environment_world(scene, generated_image("grey", np.ones((16, 32, 3), np.float32)))


@pytest.mark.parametrize("setup, count, message", [
    (lambda scene, tmp_path: setattr(scene, "world", None), 8, "has no world"),
    (_missing_file, 8, "missing on disk"),
    (_square, 8, "16x16.*twice as wide"),
    (_black, 8, "every pixel is black"),
    (_zero_strength, 8, "Strength 0"),
    (_small_probe, 0, "between 1 and 512"),
    (_small_probe, 513, "between 1 and 512"),
    (_nan_strength, 8, "Strength is nan"),
    (_nan_mapping_rotation, 8, "Rotation is \\(0.0, nan, 0.0\\)"),
])
def test_errors_leave_the_scene_as_it_was(empty_file, tmp_path, setup, count, message):
    setup(empty_file, tmp_path)
    before = scene_state(empty_file)
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.world.median_cut_lights(count=count)
    assert scene_state(empty_file) == before


def test_failed_rerun_keeps_the_previous_constellation(empty_file, bundled_probe):
    world, texture, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    bpy.ops.world.median_cut_lights(count=8)
    before = scene_state(empty_file)
    texture.projection = "MIRROR_BALL"
    with pytest.raises(RuntimeError, match="Mirror Ball"):
        bpy.ops.world.median_cut_lights(count=16)
    texture.projection = "EQUIRECTANGULAR"
    assert scene_state(empty_file) == before


def test_create_and_clear_are_single_undo_steps():
    # The declaration that makes one Ctrl+Z remove everything an operator did; test_rig.py undoes
    # and redoes Create Lights for real (the bpy module's undo stack needs an undo_push first, and
    # the operator called with undo=True as the UI calls it).
    for operator in (WORLD_OT_median_cut_lights, WORLD_OT_median_cut_lights_clear):
        assert {"REGISTER", "UNDO"} <= operator.bl_options


def test_panels_are_registered_in_world_properties_and_the_sidebar():
    world_panel, sidebar_panel = bpy.types.WORLD_PT_median_cut_lights, bpy.types.VIEW3D_PT_median_cut_lights
    assert world_panel.bl_label == sidebar_panel.bl_label == "Median Cut Lights"
    assert (world_panel.bl_space_type, world_panel.bl_context) == ("PROPERTIES", "world")
    assert (sidebar_panel.bl_space_type, sidebar_panel.bl_category) == ("VIEW_3D", "Lights")


def test_running_out_of_memory_is_one_message_and_leaves_the_scene_as_it_was(empty_file, monkeypatch):
    from addon.core import pipeline

    def exhausted(*arguments, **options):
        raise MemoryError("Unable to allocate 1.50 GiB for an array with shape (8192, 16384, 3) and data type float32")

    environment_world(empty_file, generated_image("grey", np.ones((16, 32, 3), np.float32)))
    before = scene_state(empty_file)
    monkeypatch.setattr(pipeline, "extract_lights", exhausted)
    with pytest.raises(RuntimeError, match=r"Out of memory: Unable to allocate 1\.50 GiB"):
        bpy.ops.world.median_cut_lights(count=8)
    assert scene_state(empty_file) == before
