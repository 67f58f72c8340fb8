"""The rig: lamps that follow the world's rotation, strength and the artist's controls at every frame.

Expected directions come from mathutils: the rotation Blender's animation system gives a node
at a frame, turned into a matrix by mathutils.Euler after Cycles' Mapping conventions, applied
inverted to where the core finds each light in the unrotated image.
"""

import json
import math
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest
from mathutils import Euler, Matrix, Vector

from addon.blender.lamps import COLLECTION_NAME, constellation_lamps, find_constellation
from addon.blender.panels import draw_rig
from addon.blender.rig import INTENSITY, OFFSET_NODE, RIG_NAME, ROTATION_OFFSET, SOFTNESS, find_rig, rig_status
from addon.blender.world_probe import find_world_probe
from addon.core.extract import extract_lights
from addon.core.light_list import read_light_list
from addon.core.mapping import world_radiance
from addon.core.probe import prepare_radiance

from tests.exr_files import write_exr

from .render_scene import build_diffuse_scene, configure_cycles, ground_pixel, render_animation_pixels
from .worlds import (add_environment_background, add_mapping, environment_world, generated_image, join_shaders,
                     world_tree_snapshot)

COUNT = 8
FRAMES = (1, 25, 50)
Z = Vector((0.0, 0.0, 1.0))


def probe_rgb(seed=3):
    """A small probe with two hot spots, so that the lights spread over the sphere."""
    rgb = (np.random.default_rng(seed).random((32, 64, 3)) ** 3).astype(np.float32)
    rgb[5:7, 40:42] += 50.0
    rgb[20:22, 10:12] += 20.0
    return rgb


def core_lights(rgb, count=COUNT, lookup_matrix=None, **options):
    """The core's lights of a probe seen through ``lookup_matrix`` (as Create Lights weighs a stretched world)."""
    radiance = prepare_radiance(rgb)
    if lookup_matrix is not None:
        radiance = world_radiance(radiance, lookup_matrix)
    return extract_lights(radiance, count, lookup_matrix=lookup_matrix, **options).lights


def image_directions(rgb, count=COUNT):
    """Where the core finds each light in the unrotated image."""
    return [Vector(light.direction) for light in core_lights(rgb, count)]


def under(lookup, directions):
    """World directions of image ``directions`` seen through a lookup matrix (world -> image)."""
    inverse = lookup.inverted()
    return [(inverse @ d).normalized() for d in directions]


def euler(rotation):
    return Euler(tuple(rotation), "XYZ").to_matrix()


def lamps(scene):
    return constellation_lamps(find_constellation(scene))


def assert_lamps_point(scene, expected, atol=1e-6):
    bpy.context.view_layer.update()  # the bpy module evaluates new objects only when asked
    got = [(lamp.matrix_world.to_3x3() @ Z).normalized() for lamp in lamps(scene)]
    assert len(got) == len(expected)
    np.testing.assert_allclose(np.array(got), np.array(expected), atol=atol)


def set_control(scene, name, value):
    """Set one of the rig's controls as the panel does (a script must tag the rig for an update)."""
    rig = find_rig(find_constellation(scene))
    rig[name] = value
    rig.update_tag()
    bpy.context.view_layer.update()


def assert_following(scene):
    bpy.context.view_layer.update()
    status = rig_status(scene)
    assert status is not None and status.problem == "", status and status.problem


class Keyed:
    """A rotation stored at ``path`` of a node tree: keyframe it, and read what Blender's animation
    gives it now. ``single``: one number (a Value node) that Blender gives to all three angles."""

    def __init__(self, owner, path, single=False):
        self.owner, self.path, self.single = owner, path, single

    def key(self, rotation, frame):
        parent, prop = self.path.rsplit(".", 1)
        setattr(self.owner.path_resolve(parent), prop, rotation[0] if self.single else rotation)
        self.owner.keyframe_insert(self.path, frame=frame)

    def value(self):
        value = self.owner.path_resolve(self.path)
        return (value,) * 3 if self.single else tuple(value)


def _mapping_node(scene, image):
    world, texture, _ = environment_world(scene, image)
    mapping = add_mapping(world, texture)
    return Keyed(world.node_tree, mapping.inputs["Rotation"].path_from_id("default_value"))


def _texture_mapping(scene, image):
    world, texture, _ = environment_world(scene, image)
    return Keyed(world.node_tree, f"{texture.path_from_id()}.texture_mapping.rotation")


def _mapping_group(rotation_input):
    group = bpy.data.node_groups.new("Turn", "ShaderNodeTree")
    group.interface.new_socket("Vector", in_out="INPUT", socket_type="NodeSocketVector")
    if rotation_input:
        group.interface.new_socket("Rotation", in_out="INPUT", socket_type="NodeSocketVector")
    group.interface.new_socket("Vector", in_out="OUTPUT", socket_type="NodeSocketVector")
    group_input, group_output = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    mapping = group.nodes.new("ShaderNodeMapping")
    group.links.new(group_input.outputs[0], mapping.inputs["Vector"])
    if rotation_input:
        group.links.new(group_input.outputs[1], mapping.inputs["Rotation"])
    group.links.new(mapping.outputs["Vector"], group_output.inputs[0])
    return group, mapping


def _grouped(scene, image, rotation_input):
    world, texture, _ = environment_world(scene, image)
    tree = world.node_tree
    group, mapping = _mapping_group(rotation_input)
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    tree.links.new(tree.nodes.new("ShaderNodeTexCoord").outputs["Generated"], node.inputs[0])
    tree.links.new(node.outputs[0], texture.inputs["Vector"])
    if rotation_input:  # the group node's own Rotation input, in the world's tree
        return Keyed(tree, node.inputs[1].path_from_id("default_value"))
    return Keyed(group, mapping.inputs["Rotation"].path_from_id("default_value"))  # inside the group


def _value_node(scene, image):
    world, texture, _ = environment_world(scene, image)
    mapping = add_mapping(world, texture)
    value = world.node_tree.nodes.new("ShaderNodeValue")
    world.node_tree.links.new(value.outputs[0], mapping.inputs["Rotation"])
    return Keyed(world.node_tree, value.outputs[0].path_from_id("default_value"), single=True)


ROTATION_SOURCES = {
    "mapping node": _mapping_node,
    "texture mapping": _texture_mapping,
    "mapping in a group": lambda scene, image: _grouped(scene, image, rotation_input=False),
    "group input rotation": lambda scene, image: _grouped(scene, image, rotation_input=True),
    "value node": _value_node,
}


@pytest.mark.parametrize("source", ROTATION_SOURCES)
def test_keyframed_rotation_is_followed_at_every_frame(empty_file, source):
    rgb = probe_rgb()
    rotation = ROTATION_SOURCES[source](empty_file, generated_image("probe", rgb))
    rotation.key((0.4, -1.1, 2.0), frame=1)
    rotation.key((-2.5, 0.7, -0.3), frame=50)
    empty_file.frame_set(1)
    assert bpy.ops.world.median_cut_lights(count=COUNT) == {"FINISHED"}
    image = image_directions(rgb)
    seen = set()
    for frame in FRAMES:
        empty_file.frame_set(frame)
        seen.add(tuple(round(angle, 4) for angle in rotation.value()))
        assert_lamps_point(empty_file, under(euler(rotation.value()), image))
        assert_following(empty_file)
    assert len(seen) == len(FRAMES)  # three different rotations were followed


def test_lamps_hang_from_the_rig_in_the_constellation_collection(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=(0.2, 0.3, 0.4))
    bpy.ops.world.median_cut_lights(count=COUNT)
    collection = bpy.data.collections[COLLECTION_NAME]
    rig = bpy.data.objects[RIG_NAME]
    assert rig.type == "EMPTY" and rig.name in collection.objects and rig.parent is None
    chain = [obj for obj in collection.objects if obj.type == "EMPTY"]
    assert {obj.name for obj in chain} == {RIG_NAME, f"{RIG_NAME}: Mapping",
                                           f"{RIG_NAME}: Environment Texture texture mapping"}
    assert all(lamp.parent.parent.parent == rig for lamp in lamps(empty_file))
    for name, control in ((INTENSITY, 1.0), (SOFTNESS, 1.0), (ROTATION_OFFSET, 0.0)):
        assert rig[name] == control and rig.id_properties_ui(name).as_dict()["description"]


def _mapping_matrix(node_type, rotation, scale):
    """A Mapping's lookup matrix after Cycles' svm_mapping: lookup = f(world direction)."""
    turn_scale = euler(rotation) @ Matrix.Diagonal(Vector(scale))
    return {"POINT": turn_scale, "VECTOR": turn_scale, "TEXTURE": turn_scale.inverted(),
            "NORMAL": turn_scale.inverted().transposed()}[node_type]


def test_a_chain_of_mappings_of_every_type_is_followed(empty_file):
    rgb = probe_rgb(seed=5)
    world, texture, _ = environment_world(empty_file, generated_image("probe", rgb))
    tree = world.node_tree
    inner = add_mapping(world, texture, vector_type="TEXTURE", scale=(-2.0, -2.0, -2.0))  # a point mirror
    outer = tree.nodes.new("ShaderNodeMapping")
    outer.vector_type = "VECTOR"
    outer.inputs["Scale"].default_value = (1.5, 1.5, 1.5)
    tree.links.new(inner.inputs["Vector"].links[0].from_socket, outer.inputs["Vector"])
    tree.links.new(outer.outputs["Vector"], inner.inputs["Vector"])
    own = texture.texture_mapping
    own.vector_type, own.mapping_x, own.mapping_y = "NORMAL", "Y", "X"  # the swap of X and Y is a mirror too
    own.rotation = (0.1, 0.2, 0.3)
    swap = Matrix(((0, 1, 0), (1, 0, 0), (0, 0, 1)))
    for node, rotations in ((inner, ((0.3, 0.5, -1.0), (1.2, -0.4, 2.2))), (outer, ((-0.7, 0.1, 0.4), (0.2, 1.3, -2.9)))):
        for frame, rotation in zip((1, 50), rotations):
            node.inputs["Rotation"].default_value = rotation
            node.inputs["Rotation"].keyframe_insert("default_value", frame=frame)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=COUNT)
    image = image_directions(rgb)

    def expected():
        lookup = (_mapping_matrix("NORMAL", own.rotation, own.scale) @ swap
                  @ _mapping_matrix("TEXTURE", inner.inputs["Rotation"].default_value, (-2.0, -2.0, -2.0))
                  @ _mapping_matrix("VECTOR", outer.inputs["Rotation"].default_value, (1.5, 1.5, 1.5)))
        return under(lookup, image)

    for frame in FRAMES:
        empty_file.frame_set(frame)
        assert_lamps_point(empty_file, expected())
        assert_following(empty_file)
    own.rotation = (-1.0, 0.6, 2.5)  # edited by hand
    bpy.context.view_layer.update()
    assert_lamps_point(empty_file, expected())
    assert_following(empty_file)


def test_background_strength_and_intensity_drive_every_lamp(empty_file):
    rgb = probe_rgb()
    world, _, background = environment_world(empty_file, generated_image("probe", rgb))
    tree = world.node_tree
    black = tree.nodes.new("ShaderNodeBackground")
    black.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    mix = tree.nodes.new("ShaderNodeMixShader")
    mix.inputs["Fac"].default_value = 0.25  # the HDRI gets a quarter
    tree.links.new(black.outputs[0], mix.inputs[1])
    tree.links.new(background.outputs[0], mix.inputs[2])
    tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
    strength = background.inputs["Strength"]
    for frame, value in ((1, 1.0), (50, 3.0)):
        strength.default_value = value
        strength.keyframe_insert("default_value", frame=frame)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=COUNT)
    unit = [light.strength for light in core_lights(rgb)]
    for frame, intensity in ((1, 1.0), (25, 1.0), (50, 1.0), (25, 2.5)):
        set_control(empty_file, INTENSITY, intensity)
        empty_file.frame_set(frame)
        factor = strength.default_value * 0.25 * intensity
        np.testing.assert_allclose([lamp.data.energy for lamp in lamps(empty_file)],
                                   [factor * u for u in unit], rtol=1e-6)
    assert strength.default_value != 1.0 and strength.default_value != 3.0  # frame 25 lies between the keys
    assert_following(empty_file)
    mix.inputs["Fac"].default_value = 0.5
    assert "the Mix factors on the way to it have changed" in rig_status(empty_file).problem


def test_softness_scales_the_region_angles(empty_file):
    rgb = probe_rgb()
    environment_world(empty_file, generated_image("probe", rgb))
    bpy.ops.world.median_cut_lights(count=COUNT, shadow_softness="region", angle_scale=0.5)
    assert rig_status(empty_file).soft
    for softness in (1.0, 0.2, 3.0):
        set_control(empty_file, SOFTNESS, softness)
        np.testing.assert_allclose([lamp.data.angle for lamp in lamps(empty_file)],
                                   [min(0.5 * light.angle * softness, math.pi) for light in core_lights(rgb)],
                                   rtol=1e-6)


def test_rotation_offset_turns_lamps_and_background_together(empty_file):
    rgb = probe_rgb()
    world, texture, _ = environment_world(empty_file, generated_image("probe", rgb))
    rotation = (0.3, 0.2, -0.5)
    add_mapping(world, texture, rotation=rotation)
    bpy.ops.world.median_cut_lights(count=COUNT)
    set_control(empty_file, ROTATION_OFFSET, 0.9)
    turn = Matrix.Rotation(0.9, 3, "Z")
    assert_lamps_point(empty_file, [turn @ d for d in under(euler(rotation), image_directions(rgb))])
    # the background: the world now looks up R Rz(-0.9) w, i.e. the HDRI turned by +0.9 about world Z
    np.testing.assert_allclose(find_world_probe(world).hdris[0].lookup_matrix, euler(rotation) @ turn.inverted(),
                               atol=1e-6)
    assert tuple(world.node_tree.nodes[OFFSET_NODE].inputs["Rotation"].default_value) == pytest.approx((0, 0, -0.9))
    assert_following(empty_file)


def test_every_driver_is_a_simple_expression(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=(0.1, 0.2, 0.3))
    bpy.ops.world.median_cut_lights(count=COUNT, shadow_softness="region")
    owners = [*bpy.data.objects, *bpy.data.lights, world.node_tree]
    drivers = [fcurve.driver for owner in owners if owner.animation_data for fcurve in owner.animation_data.drivers]
    assert len(drivers) == 3 + 3 + 1 + 1 + 2 * COUNT  # two stages, the offset (rig and node), energy and angle
    assert all(driver.is_simple_expression and driver.is_valid for driver in drivers)


RELOAD_CHECK = os.path.join(os.path.dirname(__file__), "reload_check.py")


def test_saved_file_follows_without_the_addon_or_python(empty_file, tmp_path):
    """A fresh Python opens the file with script auto-execution off and the add-on never
    imported: the rig still follows the keyframed rotation and strength."""
    rgb = probe_rgb()
    world, texture, background = environment_world(empty_file, generated_image("probe", rgb))
    texture.image.pack()  # a generated image is not saved otherwise
    mapping = add_mapping(world, texture)
    rotation, strength = mapping.inputs["Rotation"], background.inputs["Strength"]
    for frame, angles, value in ((1, (0.4, -1.1, 2.0), 1.0), (50, (-2.5, 0.7, -0.3), 2.0)):
        rotation.default_value, strength.default_value = angles, value
        rotation.keyframe_insert("default_value", frame=frame)
        strength.keyframe_insert("default_value", frame=frame)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=COUNT)
    path = str(tmp_path / "rigged.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    completed = subprocess.run([sys.executable, RELOAD_CHECK, path, mapping.name, *map(str, FRAMES)],
                               capture_output=True, text=True, timeout=120, cwd=str(tmp_path))
    assert completed.returncode == 0, completed.stderr[-2000:]
    seen = json.loads(completed.stdout.strip().splitlines()[-1])
    # the bpy module runs Python drivers even with auto-execution off (tried), so what makes these
    # independent of Python is that Blender evaluates every one of them as a simple expression
    assert not seen["addon_imported"] and seen["drivers"] == [[True, True]] * (3 + 3 + 1 + 1 + COUNT)
    image, unit = image_directions(rgb), [light.strength for light in core_lights(rgb)]
    for frame in FRAMES:
        at = seen["frames"][str(frame)]
        np.testing.assert_allclose(at["directions"], under(euler(at["rotation"]), image), atol=1e-6)
        np.testing.assert_allclose(at["energies"], [at["strength"] * u for u in unit], rtol=1e-6)
    assert seen["frames"]["25"]["strength"] not in (1.0, 2.0)


def test_shadow_moves_to_the_other_side_in_an_animation_render(empty_file, tmp_path):
    # ambient 0.02 and a bright patch at azimuth 0 (+X), 45 degrees up; the Mapping turns it by
    # 180 degrees about Z between frames 1 and 2, so the sphere's shadow moves from -X to +X
    rgb = np.full((32, 64, 3), 0.02, np.float32)
    rgb[7:9, 31:33] = 2000.0
    world, texture, _ = environment_world(empty_file, write_exr(tmp_path / "spot.exr", rgb))
    rotation = add_mapping(world, texture).inputs["Rotation"]
    for frame, angle in ((1, 0.0), (2, math.pi)):
        rotation.default_value = (0.0, 0.0, angle)
        rotation.keyframe_insert("default_value", frame=frame)
    build_diffuse_scene(empty_file)
    configure_cycles(empty_file, 16)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=4)
    empty_file.frame_start, empty_file.frame_end = 1, 2
    frames = render_animation_pixels(empty_file, str(tmp_path), "spot")
    left, right = ground_pixel(empty_file, -1.6), ground_pixel(empty_file, 1.6)
    sides = [(pixels.mean(axis=2)[left], pixels.mean(axis=2)[right]) for pixels in frames]
    (left_1, right_1), (left_2, right_2) = sides
    assert left_1 < 0.3 * right_1 and right_2 < 0.3 * left_2, sides


def test_undo_of_create_lights_removes_rig_and_lamps(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=(0.1, 0.2, 0.3))
    before = world_tree_snapshot(world)
    bpy.ops.ed.undo_push(message="before Create Lights")
    bpy.ops.world.median_cut_lights("EXEC_DEFAULT", True, count=COUNT)  # True: push an undo step, as the UI does
    assert RIG_NAME in bpy.data.objects and len(bpy.data.lights) == COUNT
    bpy.ops.ed.undo()
    assert RIG_NAME not in bpy.data.objects and len(bpy.data.lights) == 0 and not bpy.data.collections
    assert world_tree_snapshot(bpy.context.scene.world) == before
    bpy.ops.ed.redo()  # and Create Lights was one step
    assert RIG_NAME in bpy.data.objects and len(bpy.data.lights) == COUNT


def test_clear_removes_the_rig_its_drivers_and_nothing_else(empty_file):
    world, texture, background = environment_world(empty_file, generated_image("probe", probe_rgb()))
    rotation = add_mapping(world, texture).inputs["Rotation"]
    rotation.keyframe_insert("default_value", frame=1)  # the user's own animation of the world
    prop = bpy.data.objects.new("Prop", None)  # and a user driver that reads the world
    empty_file.collection.objects.link(prop)
    variable = prop.driver_add("location", 2).driver.variables.new()
    variable.targets[0].id_type, variable.targets[0].id = "WORLD", world
    variable.targets[0].data_path = f"node_tree.{background.inputs['Strength'].path_from_id('default_value')}"
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=COUNT)
    bpy.ops.world.median_cut_lights(count=4)
    bpy.ops.world.median_cut_lights_clear()
    assert [obj.name for obj in bpy.data.objects] == ["Prop"] and not bpy.data.lights
    assert len(prop.animation_data.drivers) == 1 and prop.animation_data.drivers[0].driver.is_valid
    assert world_tree_snapshot(world) == before
    assert [fcurve.data_path for fcurve in world.node_tree.animation_data.drivers] == []
    assert world.node_tree.animation_data.action is not None


def test_clear_leaves_no_animation_data_it_made(empty_file):
    world, _, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    bpy.ops.world.median_cut_lights(count=COUNT)
    assert world.node_tree.animation_data is not None  # the offset node's driver
    bpy.ops.world.median_cut_lights_clear()
    assert world.node_tree.animation_data is None


def test_rerun_replaces_the_rig_and_keeps_its_controls(empty_file):
    rgb = probe_rgb()
    world, texture, _ = environment_world(empty_file, generated_image("probe", rgb))
    rotation = (0.5, -0.2, 1.3)
    add_mapping(world, texture, rotation=rotation)
    bpy.ops.world.median_cut_lights(count=COUNT)
    set_control(empty_file, INTENSITY, 2.0)
    set_control(empty_file, ROTATION_OFFSET, 0.4)
    bpy.ops.world.median_cut_lights(count=4)
    rig = find_rig(find_constellation(empty_file))
    assert (rig[INTENSITY], rig[ROTATION_OFFSET]) == (2.0, pytest.approx(0.4))
    assert sum(obj.name.startswith(RIG_NAME) for obj in bpy.data.objects) == 3
    assert [node.name for node in world.node_tree.nodes].count(OFFSET_NODE) == 1
    turn = Matrix.Rotation(0.4, 3, "Z")
    assert_lamps_point(empty_file, [turn @ d for d in under(euler(rotation), image_directions(rgb, 4))])
    np.testing.assert_allclose([lamp.data.energy for lamp in lamps(empty_file)],
                               [2.0 * light.strength for light in core_lights(rgb, 4)], rtol=1e-6)
    assert_following(empty_file)


def test_bake_leaves_plain_lamps_as_they_are_now(empty_file):
    rgb = probe_rgb()
    world, texture, background = environment_world(empty_file, generated_image("probe", rgb))
    before = world_tree_snapshot(world)
    rotation = add_mapping(world, texture).inputs["Rotation"]
    for frame, angles in ((1, (0.0, 0.0, 0.0)), (50, (1.0, -0.5, 2.0))):
        rotation.default_value = angles
        rotation.keyframe_insert("default_value", frame=frame)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=COUNT, shadow_softness="region")
    set_control(empty_file, SOFTNESS, 0.5)
    empty_file.frame_set(25)
    at_25 = under(euler(rotation.default_value), image_directions(rgb))
    energies, angles = ([getattr(lamp.data, name) for lamp in lamps(empty_file)] for name in ("energy", "angle"))
    assert bpy.ops.world.median_cut_lights_bake() == {"FINISHED"}
    assert not any(obj.name.startswith(RIG_NAME) for obj in bpy.data.objects)
    assert all(lamp.parent is None and lamp.data.animation_data is None for lamp in lamps(empty_file))
    assert rig_status(empty_file) is None
    empty_file.frame_set(50)  # plain lamps stay put
    assert_lamps_point(empty_file, at_25, atol=2e-6)  # a bake turns them once more in single precision
    assert [lamp.data.energy for lamp in lamps(empty_file)] == energies
    assert [lamp.data.angle for lamp in lamps(empty_file)] == angles
    bpy.ops.world.median_cut_lights_clear()
    assert [obj.name for obj in bpy.data.objects] == []
    world.node_tree.nodes.remove(world.node_tree.nodes["Mapping"])
    world.node_tree.nodes.remove(world.node_tree.nodes["Texture Coordinate"])
    world.node_tree.animation_data_clear()
    assert world_tree_snapshot(world) == before


def test_export_writes_the_lights_of_the_current_frame(empty_file, tmp_path):
    rgb = probe_rgb()
    world, texture, background = environment_world(empty_file, generated_image("probe", rgb))
    rotation, strength = add_mapping(world, texture).inputs["Rotation"], background.inputs["Strength"]
    for frame, angles, value in ((1, (0.2, 0.1, 0.0), 1.0), (50, (-1.0, 0.9, 2.4), 4.0)):
        rotation.default_value, strength.default_value = angles, value
        rotation.keyframe_insert("default_value", frame=frame)
        strength.keyframe_insert("default_value", frame=frame)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=COUNT)
    empty_file.frame_set(25)
    target = tmp_path / "lights.json"
    assert bpy.ops.world.median_cut_lights_export(filepath=str(target)) == {"FINISHED"}
    document = read_light_list(target)
    lights = core_lights(rgb)
    np.testing.assert_allclose([light["direction"] for light in document["lights"]],
                               under(euler(rotation.default_value), image_directions(rgb)), atol=1e-6)
    np.testing.assert_allclose([light["strength"] for light in document["lights"]],
                               [strength.default_value * light.strength for light in lights], rtol=1e-6)
    np.testing.assert_allclose(document["total_rgb"], np.sum([light["rgb"] for light in document["lights"]], axis=0))
    assert document["strength_scale"] == pytest.approx(strength.default_value, rel=1e-6)
    np.testing.assert_allclose(euler(np.radians(document["rotation_euler_deg"])), euler(rotation.default_value),
                               atol=1e-6)


def _changed_image(scene, world, texture):
    texture.image = generated_image("other", probe_rgb(seed=9))


def _other_world(scene, world, texture):
    environment_world(scene, generated_image("other", probe_rgb(seed=9)))


def _vector_rotate(scene, world, texture):
    tree = world.node_tree
    turn = tree.nodes.new("ShaderNodeVectorRotate")
    tree.links.new(tree.nodes["Texture Coordinate"].outputs["Generated"], turn.inputs["Vector"])
    tree.links.new(turn.outputs["Vector"], tree.nodes[OFFSET_NODE].inputs["Vector"])


def _renamed_mapping(scene, world, texture):
    world.node_tree.nodes["Mapping"].name = "Turntable"


def _unparented_lamp(scene, world, texture):
    lamp = lamps(scene)[3]
    lamp.parent = None


def _non_uniform_scale(scene, world, texture):
    world.node_tree.nodes["Mapping"].inputs["Scale"].default_value = (1.0, 1.0, 2.0)


def _deleted_mapping(scene, world, texture):
    world.node_tree.nodes.remove(world.node_tree.nodes["Mapping"])  # its links go with it


def _dissolved_mapping(scene, world, texture):
    """Deleted with its links reconnected (Ctrl X): the offset node feeds the texture directly."""
    tree = world.node_tree
    tree.links.new(tree.nodes[OFFSET_NODE].outputs["Vector"], texture.inputs["Vector"])
    tree.nodes.remove(tree.nodes["Mapping"])


def _deleted_offset_node(scene, world, texture):
    world.node_tree.nodes.remove(world.node_tree.nodes[OFFSET_NODE])


def _deleted_lamps(scene, world, texture):
    bpy.data.batch_remove(lamps(scene))


def _keyed_energy_driver(scene, world, texture):
    """A lamp as an earlier version made it: its energy driver maps its value through keys (0, 0) and (1, 1)."""
    fcurve = lamps(scene)[0].data.animation_data.drivers.find("energy")
    for point in ((0.0, 0.0), (1.0, 1.0)):
        fcurve.keyframe_points.insert(*point)


def _strength_from_a_value_node(scene, world, texture):
    tree = world.node_tree
    value = tree.nodes.new("ShaderNodeValue")
    value.outputs[0].default_value = 2.0
    tree.links.new(value.outputs[0], tree.nodes["Background"].inputs["Strength"])


@pytest.mark.parametrize("change, message", [
    (_changed_image, "Image 'other' has changed"),
    (_other_world, "world is now 'World.001'; these lights follow 'World'"),
    (_vector_rotate, "vector comes from 'Vector Rotate'"),
    (_renamed_mapping, "Mapping nodes have changed"),
    (_unparented_lamp, "'Median Cut Light 3' no longer hangs from the rig"),
    (_non_uniform_scale, "Mapping nodes have changed"),
    (_strength_from_a_value_node, "Background strength"),
    (_deleted_mapping, "Mapping nodes have changed since these lights were made: node 'Mapping' is no longer there"),
    (_dissolved_mapping, "Mapping nodes have changed since these lights were made: node 'Mapping' is no longer there"),
    (_deleted_offset_node, f"The Mapping node '{OFFSET_NODE}' (the Rotation Offset) has been deleted"),
    (_deleted_lamps, "Every lamp of these Median Cut Lights has been deleted: click Update Lights"),
    (_keyed_energy_driver, "made by an earlier Median Cut Lights, whose drivers switch dim lamps off"),
])
def test_the_panel_says_when_the_rig_cannot_follow_and_update_fixes_it(empty_file, change, message):
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=(0.3, 0.6, -0.2))
    bpy.ops.world.median_cut_lights(count=6, shadow_softness="region", angle_scale=0.5)
    change(empty_file, world, texture)
    bpy.context.view_layer.update()
    status = rig_status(empty_file)
    assert message in status.problem
    layout = FakeLayout()
    draw_rig(layout, empty_file)
    assert layout.operators == ["world.median_cut_lights_update", "world.median_cut_lights_bake"]
    assert message.split("'")[0] in " ".join(layout.labels)
    unreadable = {_vector_rotate: "its vector comes from 'Vector Rotate'",
                  _deleted_offset_node: "Mapping 'Mapping' has nothing connected to its Vector input"}
    if change in unreadable:  # the world cannot become lights any more: Update says so, as Create Lights does
        assert unreadable[change] in status.problem
        with pytest.raises(RuntimeError, match=unreadable[change]):
            bpy.ops.world.median_cut_lights_update()
        return
    assert bpy.ops.world.median_cut_lights_update() == {"FINISHED"}
    assert_following(empty_file)
    assert len(lamps(empty_file)) == 6 and all(lamp.data.angle > 0 for lamp in lamps(empty_file))


class FakeLayout:
    """Records what a panel draws (labels, operator buttons, properties), for draw functions."""

    def __init__(self, root=None):
        self.root = root or self
        if root is None:
            self.labels, self.operators, self.props = [], [], []

    def label(self, text="", icon="NONE"):
        self.root.labels.append(text)

    def operator(self, idname, **options):
        self.root.operators.append(idname)

    def prop(self, data, path, **options):
        self.root.props.append(path)

    def box(self):
        return FakeLayout(self.root)

    column = row = lambda self, **options: FakeLayout(self.root)


def test_the_panel_says_when_every_plain_lamp_is_gone(empty_file):
    environment_world(empty_file, generated_image("probe", probe_rgb()))
    bpy.ops.world.median_cut_lights(count=COUNT)
    bpy.ops.world.median_cut_lights_bake()
    layout = FakeLayout()
    draw_rig(layout, empty_file)
    assert layout.labels == ["Plain lamps: they do not follow the world"]
    bpy.data.batch_remove(lamps(empty_file))
    layout = FakeLayout()
    draw_rig(layout, empty_file)
    assert " ".join(layout.labels) == ("Every lamp of these Median Cut Lights has been deleted: click Update Lights to "
                                       "make them again, or Clear Lights to remove the rest")
    assert layout.operators == ["world.median_cut_lights_update"]
    assert bpy.ops.world.median_cut_lights_update() == {"FINISHED"} and len(lamps(empty_file)) == COUNT


def test_the_panel_shows_the_controls_of_a_following_rig(empty_file):
    environment_world(empty_file, generated_image("probe", probe_rgb()))
    bpy.ops.world.median_cut_lights(count=COUNT)
    layout = FakeLayout()
    draw_rig(layout, empty_file)
    assert layout.labels == ["Following the world's rotation and strength"]
    assert layout.props == [f'["{INTENSITY}"]', f'["{SOFTNESS}"]', f'["{ROTATION_OFFSET}"]']
    assert layout.operators == ["world.median_cut_lights_bake"]


def test_non_uniform_scale_is_kept_and_the_turns_outside_it_are_followed(empty_file):
    rgb = probe_rgb()
    world, texture, _ = environment_world(empty_file, generated_image("probe", rgb))
    tree = world.node_tree
    stretch = add_mapping(world, texture, rotation=(0.2, 0.0, 0.5), scale=(1.0, 1.0, 1.6))
    outer = tree.nodes.new("ShaderNodeMapping")
    tree.links.new(stretch.inputs["Vector"].links[0].from_socket, outer.inputs["Vector"])
    tree.links.new(outer.outputs["Vector"], stretch.inputs["Vector"])
    rotation = outer.inputs["Rotation"]
    for frame, angles in ((1, (0.0, 0.0, 0.0)), (50, (0.8, -0.6, 2.0))):
        rotation.default_value = angles
        rotation.keyframe_insert("default_value", frame=frame)
    empty_file.frame_set(1)
    bpy.ops.world.median_cut_lights(count=COUNT)
    status = rig_status(empty_file)
    assert status.problem == "" and "'Mapping' has a non-uniform Scale" in status.note
    stretch_matrix = euler((0.2, 0.0, 0.5)) @ Matrix.Diagonal(Vector((1.0, 1.0, 1.6)))
    for frame in FRAMES:
        empty_file.frame_set(frame)
        lookup = stretch_matrix @ euler(rotation.default_value)
        fresh = core_lights(rgb, lookup_matrix=np.array(lookup))  # a fresh Create Lights at this frame
        assert_lamps_point(empty_file, [Vector(light.direction) for light in fresh])
        assert_following(empty_file)
    stretch.inputs["Rotation"].default_value = (0.0, 0.0, 0.0)  # inside the stretch: cannot be followed
    bpy.context.view_layer.update()
    assert rig_status(empty_file).problem == "The lamps no longer match the world's rotation"


def test_moved_lamp_is_still_part_of_the_constellation(empty_file):
    environment_world(empty_file, generated_image("probe", probe_rgb()))
    bpy.ops.world.median_cut_lights(count=COUNT)
    elsewhere = bpy.data.collections.new("Elsewhere")
    empty_file.collection.children.link(elsewhere)
    lamp = bpy.data.objects["Median Cut Light 2"]
    bpy.data.collections[COLLECTION_NAME].objects.unlink(lamp)
    elsewhere.objects.link(lamp)
    empty_file.collection.objects.link(bpy.data.objects["Median Cut Light 5"])  # linked twice
    bpy.ops.world.median_cut_lights(count=COUNT)
    assert sum(obj.type == "LIGHT" for obj in bpy.data.objects) == COUNT and len(bpy.data.lights) == COUNT
    bpy.data.collections[COLLECTION_NAME].objects.unlink(bpy.data.objects["Median Cut Light 4"])
    elsewhere.objects.link(bpy.data.objects["Median Cut Light 4"])
    bpy.ops.world.median_cut_lights_clear()
    assert not bpy.data.objects and not bpy.data.lights and list(bpy.data.collections) == [elsewhere]


def test_renamed_world_is_found_by_pointer(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=(0.1, 0.0, 0.7))
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=COUNT)
    world.name = "Renamed Sky"
    other, _, _ = environment_world(empty_file, generated_image("other", probe_rgb(seed=9)))
    assert "these lights follow 'Renamed Sky'" in rig_status(empty_file).problem
    bpy.ops.world.median_cut_lights_clear()
    assert world_tree_snapshot(world) == before
    assert empty_file.world == other and not other.keys()


def test_rerun_on_a_world_no_rig_can_follow_leaves_plain_lamps(empty_file):
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=(0.1, 0.2, 0.3))
    before = world_tree_snapshot(world)
    bpy.ops.world.median_cut_lights(count=COUNT)
    _, second = add_environment_background(world, generated_image("other", probe_rgb(seed=9)))
    join_shaders(world, world.node_tree.nodes["Background"], second, "ShaderNodeAddShader")
    assert bpy.ops.world.median_cut_lights(count=COUNT) == {"FINISHED"}
    assert not any(obj.name.startswith(RIG_NAME) for obj in bpy.data.objects) and rig_status(empty_file) is None
    assert all(lamp.parent is None and lamp.data.animation_data is None for lamp in lamps(empty_file))
    assert OFFSET_NODE not in world.node_tree.nodes
    bpy.ops.world.median_cut_lights_clear()
    world.node_tree.nodes.remove(world.node_tree.nodes[second.name])
    world.node_tree.nodes.remove(world.node_tree.nodes["Add Shader"])
    world.node_tree.nodes.remove(world.node_tree.nodes["Environment Texture.001"])
    world.node_tree.links.new(world.node_tree.nodes["Background"].outputs[0],
                              world.node_tree.nodes["World Output"].inputs["Surface"])
    assert world_tree_snapshot(world) == before
