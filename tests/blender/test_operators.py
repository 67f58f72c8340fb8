"""The Create / Clear / Export operators on real probes: lamps, world restore, JSON, errors."""

import os

import bpy
import numpy as np
import pytest
from mathutils import Vector

from addon.blender.lamps import COLLECTION_NAME, LAMP_KEY
from addon.blender.operators import WORLD_OT_median_cut_lights, WORLD_OT_median_cut_lights_clear
from addon.blender.preview import PREVIEW_IMAGE
from addon.core.extract import extract_lights
from addon.core.light_list import read_light_list
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from addon.core.sphere import euler_xyz_matrix

from tests.exr_files import write_exr

from .worlds import add_mapping, environment_world, generated_image, world_tree_snapshot


def core_lights(path, count, rotation_deg=(0.0, 0.0, 0.0), strength=1.0):
    """The LightSet the core computes for a probe file, independently of Blender."""
    return extract_lights(prepare_radiance(read_probe_pixels(path)), count,
                          lookup_matrix=euler_xyz_matrix(rotation_deg), strength_scale=strength)


def lamps(scene):
    collection = bpy.data.collections[COLLECTION_NAME]
    assert collection.name in scene.collection.children
    return sorted(collection.objects, key=lambda obj: obj[LAMP_KEY])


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
    np.testing.assert_allclose(total, expected.total_rgb, rtol=1e-5)


def test_mapping_rotation_turns_the_lamps(empty_file, bundled_probe):
    path = bundled_probe("city.exr")
    world, texture, _ = environment_world(empty_file, path)
    rotation = (20.0, -35.0, 110.0)
    add_mapping(world, texture, rotation=np.radians(rotation))
    bpy.ops.world.median_cut_lights(count=16)
    expected = core_lights(path, 16, rotation_deg=rotation)
    for lamp, light in zip(lamps(empty_file), expected.lights):
        np.testing.assert_allclose(lamp.matrix_world.to_3x3() @ Vector((0, 0, 1)), light.direction, atol=1e-5)


def test_region_shadows_use_the_region_angle(empty_file, bundled_probe):
    path = bundled_probe("studio.exr")
    environment_world(empty_file, path)
    bpy.ops.world.median_cut_lights(count=8, shadow_softness="REGION", angle_scale=0.5)
    for lamp, light in zip(lamps(empty_file), core_lights(path, 8).lights):
        assert lamp.data.angle == pytest.approx(min(0.5 * light.angle, np.pi), rel=1e-6)


def test_rerun_replaces_the_constellation_and_keeps_user_lights(empty_file, bundled_probe):
    environment_world(empty_file, bundled_probe("forest.exr"))
    user_lamp = bpy.data.objects.new("Key Light", bpy.data.lights.new("Key Light", "POINT"))
    empty_file.collection.objects.link(user_lamp)
    bpy.ops.world.median_cut_lights(count=32)
    bpy.ops.world.median_cut_lights(count=5)
    assert len(lamps(empty_file)) == 5
    assert sorted(bpy.data.lights.keys()) == sorted(["Key Light"] + [f"Median Cut Light {i}" for i in range(5)])
    assert len(bpy.data.objects) == 6 and len(bpy.data.collections) == 1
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
    if keep_glossy:
        assert factor.operation == "MAXIMUM"
        assert {link.from_socket.name for s in factor.inputs[:2] for link in s.links} == {"Is Camera Ray",
                                                                                        "Is Glossy Ray"}
    else:
        assert mix.inputs["Fac"].links[0].from_socket.name == "Is Camera Ray"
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


def test_world_left_alone_when_asked(empty_file, bundled_probe):
    world, _, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=4, hide_world_lighting=False)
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
    np.testing.assert_allclose(document["total_rgb"], expected.total_rgb, rtol=1e-9)
    np.testing.assert_allclose([light["direction"] for light in document["lights"]],
                               [light.direction for light in expected.lights], atol=1e-12)


def test_variance_method_and_irradiance_error_reach_the_export(empty_file, bundled_probe, tmp_path):
    path = bundled_probe("forest.exr")
    environment_world(empty_file, path)
    errors = {}
    for method, core_method in (("MEDIAN_CUT", "median-cut"), ("VARIANCE", "variance")):
        assert bpy.ops.world.median_cut_lights(count=32, method=method) == {"FINISHED"}
        target = tmp_path / f"{method}.json"
        bpy.ops.world.median_cut_lights_export(filepath=str(target))
        document = read_light_list(target)
        expected = extract_lights(prepare_radiance(read_probe_pixels(path)), 32, method=core_method)
        assert document["method"] == core_method
        np.testing.assert_allclose([light["region"] for light in document["lights"]],
                                   [light.region for light in expected.lights])
        errors[method] = document["irradiance_error"]
        assert 0 < errors[method]["rms"] <= errors[method]["max"] < 0.2
    assert errors["VARIANCE"]["rms"] < errors["MEDIAN_CUT"]["rms"]


def test_export_errors_leave_no_file(empty_file, bundled_probe, tmp_path):
    with pytest.raises(RuntimeError, match="no Median Cut Lights to export"):
        bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "none.json"))
    environment_world(empty_file, bundled_probe("forest.exr"))
    bpy.ops.world.median_cut_lights(count=4)
    with pytest.raises(RuntimeError, match="Cannot write"):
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


def _no_texture(scene, tmp_path):
    environment_world(scene, generated_image("grey", np.ones((16, 32, 3), np.float32)))
    tree = scene.world.node_tree
    tree.nodes.remove(tree.nodes["Environment Texture"])


def _small_probe(scene, tmp_path):
    environment_world(scene, generated_image("grey", np.ones((16, 32, 3), np.float32)))


@pytest.mark.parametrize("setup, count, message", [
    (lambda scene, tmp_path: setattr(scene, "world", None), 8, "has no world"),
    (_no_texture, 8, "no Environment Texture"),
    (_missing_file, 8, "missing on disk"),
    (_square, 8, "16x16.*twice as wide"),
    (_black, 8, "every pixel is black"),
    (_zero_strength, 8, "Strength 0"),
    (_small_probe, 0, "between 1 and 512"),
    (_small_probe, 513, "between 1 and 512"),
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
    # The bpy module has no undo stack (ed.undo's poll fails without a real window), so this
    # checks the declaration that makes one Ctrl+Z in Blender remove everything an operator did.
    for operator in (WORLD_OT_median_cut_lights, WORLD_OT_median_cut_lights_clear):
        assert {"REGISTER", "UNDO"} <= operator.bl_options


def test_panels_are_registered_in_world_properties_and_the_sidebar():
    world_panel, sidebar_panel = bpy.types.WORLD_PT_median_cut_lights, bpy.types.VIEW3D_PT_median_cut_lights
    assert world_panel.bl_label == sidebar_panel.bl_label == "Median Cut Lights"
    assert (world_panel.bl_space_type, world_panel.bl_context) == ("PROPERTIES", "world")
    assert (sidebar_panel.bl_space_type, sidebar_panel.bl_category) == ("VIEW_3D", "Lights")


def test_running_out_of_memory_is_one_message_and_leaves_the_scene_as_it_was(empty_file, monkeypatch):
    from addon.blender.operators import create_lights

    def exhausted(*arguments, **options):
        raise MemoryError("Unable to allocate 1.50 GiB for an array with shape (8192, 16384, 3) and data type float32")

    environment_world(empty_file, generated_image("grey", np.ones((16, 32, 3), np.float32)))
    before = scene_state(empty_file)
    monkeypatch.setattr(create_lights, "extract_lights", exhausted)
    with pytest.raises(RuntimeError, match=r"Out of memory: Unable to allocate 1\.50 GiB"):
        bpy.ops.world.median_cut_lights(count=8)
    assert scene_state(empty_file) == before
