"""Worlds Create Lights edits that are not the scene's alone: a world linked from a library (which
keeps none of the edits) and a world that several scenes share (one set of edits serves them all).

Expected directions come from mathutils: the HDRI's lookup seen through the Rotation Offset, as in
test_rig; "the background" is the lookup matrix the world shows now (find_world_probe).
"""

import os

import bpy
import numpy as np
import pytest
from mathutils import Matrix

from addon.blender.lamps import constellation_lamps, find_constellation
from addon.blender.panels import draw_rig
from addon.blender.rig import OFFSET_NODE, RIG_NAME, ROTATION_OFFSET, find_rig, rig_status
from addon.blender.world_probe import find_world_probe
from addon.blender.world_visibility import is_world_lighting_hidden

from .test_operators import scene_state
from .test_rig import FakeLayout, euler, image_directions, probe_rgb, under
from .worlds import add_mapping, environment_world, generated_image, world_tree_snapshot

COUNT = 6
ROTATION = (0.3, -0.2, 0.8)


def in_scene(scene, operator, **options):
    """Run ``operator`` (a bpy.ops callable) with ``scene`` as the context's scene."""
    with bpy.context.temp_override(scene=scene):
        return operator(**options)


def directions(scene):
    """Where each of ``scene``'s lamps' light comes from, as that scene's depsgraph has it now."""
    depsgraph = scene.view_layers[0].depsgraph
    depsgraph.update()
    return [(lamp.evaluated_get(depsgraph).matrix_world.to_3x3().col[2]).normalized()
            for lamp in constellation_lamps(find_constellation(scene))]


def set_offset(scene, value):
    """Turn the Rotation Offset that ``scene``'s panel shows, as the panel does."""
    control = rig_status(scene).offset_rig
    control[ROTATION_OFFSET] = value
    control.update_tag()
    for each in bpy.data.scenes:
        each.view_layers[0].depsgraph.update()


def shared_world(empty_file):
    """New scenes 'A' and 'B' (beside the window's own) lit by one world with a Mapping rotation."""
    world, texture, _ = environment_world(empty_file, generated_image("probe", probe_rgb()))
    add_mapping(world, texture, rotation=ROTATION)
    empty_file.world = None
    first, second = bpy.data.scenes.new("A"), bpy.data.scenes.new("B")
    first.world = second.world = world
    return first, second, world


def assert_turned_by(world, scenes, offset):
    """The background and every scene's lamps turned by ``offset`` about world Z, together."""
    turn = Matrix.Rotation(offset, 3, "Z")
    np.testing.assert_allclose(find_world_probe(world).hdris[0].lookup_matrix, euler(ROTATION) @ turn.inverted(),
                               atol=1e-6)
    expected = [turn @ d for d in under(euler(ROTATION), image_directions(probe_rgb(), COUNT))]
    for scene in scenes:
        np.testing.assert_allclose(np.array(directions(scene)), np.array(expected), atol=1e-6, err_msg=scene.name)


def test_two_scenes_sharing_a_world_share_its_rotation_offset(empty_file):
    first, second, world = shared_world(empty_file)
    assert in_scene(first, bpy.ops.world.median_cut_lights, count=COUNT) == {"FINISHED"}
    assert in_scene(second, bpy.ops.world.median_cut_lights, count=COUNT) == {"FINISHED"}
    assert [node.name for node in world.node_tree.nodes].count(OFFSET_NODE) == 1
    set_offset(first, 0.7)
    assert_turned_by(world, (first, second), 0.7)
    set_offset(second, -1.2)  # the same control, from the other scene's panel
    assert_turned_by(world, (first, second), -1.2)
    for scene, other in ((first, second), (second, first)):
        status = rig_status(scene)
        assert status.problem == "" and status.sharing == f"World 'World' also lights scene '{other.name}': " \
                                                          "the Rotation Offset turns its lights too"
        layout = FakeLayout()
        draw_rig(layout, scene)
        assert status.sharing in " ".join(layout.labels) and f'["{ROTATION_OFFSET}"]' in layout.props


def test_clear_in_one_scene_leaves_the_world_as_the_other_needs_it(empty_file, capfd):
    first, second, world = shared_world(empty_file)
    before = world_tree_snapshot(world)
    in_scene(first, bpy.ops.world.median_cut_lights, count=COUNT)
    in_scene(second, bpy.ops.world.median_cut_lights, count=COUNT)
    set_offset(first, 0.4)
    capfd.readouterr()
    assert in_scene(first, bpy.ops.world.median_cut_lights_clear) == {"FINISHED"}
    assert f"Removed {COUNT} lights; render settings restored; world 'World' stays hidden for scene 'B'" \
        in capfd.readouterr().out
    assert find_constellation(first) is None and is_world_lighting_hidden(world)  # B is not lit twice
    assert rig_status(second).problem == "" and rig_status(second).sharing == ""
    assert_turned_by(world, (second,), 0.4)  # the offset passed to B's rig, as it was
    set_offset(second, 1.1)
    assert_turned_by(world, (second,), 1.1)
    assert in_scene(second, bpy.ops.world.median_cut_lights_clear) == {"FINISHED"}
    assert f"Removed {COUNT} lights; world lighting restored; render settings restored" in capfd.readouterr().out
    assert world_tree_snapshot(world) == before and not bpy.data.objects


def test_bake_in_one_scene_keeps_the_other_following(empty_file):
    first, second, world = shared_world(empty_file)
    in_scene(first, bpy.ops.world.median_cut_lights, count=COUNT)
    in_scene(second, bpy.ops.world.median_cut_lights, count=COUNT)
    set_offset(second, 0.5)
    assert in_scene(first, bpy.ops.world.median_cut_lights_bake) == {"FINISHED"}
    assert find_rig(find_constellation(first)) is None
    assert rig_status(second).problem == ""
    set_offset(second, -0.6)
    assert_turned_by(world, (second,), -0.6)


def test_reruns_in_either_scene_keep_both_following_the_turned_world(empty_file):
    first, second, world = shared_world(empty_file)
    for scene in (first, second):
        in_scene(scene, bpy.ops.world.median_cut_lights, count=COUNT)
    set_offset(second, 0.6)
    for scene in (first, second, first):
        in_scene(scene, bpy.ops.world.median_cut_lights, count=COUNT)
        assert_turned_by(world, (first, second), 0.6)
    set_offset(first, 0.25)
    assert_turned_by(world, (first, second), 0.25)
    assert rig_status(first).problem == rig_status(second).problem == ""


@pytest.mark.parametrize("first_options, second_options, made_with", [
    ({}, {"keep_glossy": True}, "Hide World Lighting on, World in Reflections off"),
    ({"keep_glossy": True}, {}, "Hide World Lighting on, World in Reflections on"),
    ({}, {"hide_world_lighting": False}, "Hide World Lighting on, World in Reflections off"),
    ({"hide_world_lighting": False}, {}, "Hide World Lighting off"),
])
def test_a_shared_world_hidden_another_way_is_refused(empty_file, first_options, second_options, made_with):
    first, second, world = shared_world(empty_file)
    in_scene(first, bpy.ops.world.median_cut_lights, count=COUNT, **first_options)
    before = scene_state(first), world_tree_snapshot(world), sorted(obj.name for obj in second.objects)
    with pytest.raises(RuntimeError) as raised:
        in_scene(second, bpy.ops.world.median_cut_lights, count=COUNT, **second_options)
    assert str(raised.value).strip() == (
        f"Error: World 'World' also lights scene 'A', whose Median Cut Lights were made with {made_with}: "
        "make these with the same settings, or give this scene a world of its own")
    assert (scene_state(first), world_tree_snapshot(world), sorted(obj.name for obj in second.objects)) == before
    assert rig_status(first).problem == ""


@pytest.mark.parametrize("gone", ["scene", "rig"])
def test_the_other_scene_removed_without_clear_leaves_update_to_fix_it(empty_file, gone):
    first, second, world = shared_world(empty_file)
    in_scene(first, bpy.ops.world.median_cut_lights, count=COUNT)
    in_scene(second, bpy.ops.world.median_cut_lights, count=COUNT)
    if gone == "scene":
        bpy.data.scenes.remove(first)
    else:  # the rig whose control turns the shared offset
        bpy.data.objects.remove(find_rig(find_constellation(first)))
    assert rig_status(second).problem == ("The Rotation Offset belonged to another scene's Median Cut Lights, "
                                          "which are gone: click Update Lights")
    assert in_scene(second, bpy.ops.world.median_cut_lights_update) == {"FINISHED"}
    assert rig_status(second).problem == ""
    set_offset(second, 0.9)
    assert_turned_by(world, (second,), 0.9)


def library_file(folder, build):
    """Save what ``build`` makes (a list of IDs) into a library .blend in ``folder``; returns its path."""
    path = os.path.join(str(folder), "library.blend")
    bpy.data.libraries.write(path, set(build()), fake_user=True)
    return path


def _library_world():
    world, texture, _ = environment_world(bpy.context.scene, generated_image("sky", probe_rgb()))
    world.name = "Sky"
    texture.image.pack()
    return [world]


def _library_group():
    group = bpy.data.node_groups.new("Turn", "ShaderNodeTree")
    group.interface.new_socket("Vector", in_out="INPUT", socket_type="NodeSocketVector")
    group.interface.new_socket("Vector", in_out="OUTPUT", socket_type="NodeSocketVector")
    group_input, group_output = group.nodes.new("NodeGroupInput"), group.nodes.new("NodeGroupOutput")
    mapping = group.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = ROTATION
    group.links.new(group_input.outputs[0], mapping.inputs["Vector"])
    group.links.new(mapping.outputs["Vector"], group_output.inputs[0])
    return [group]


def _linked(path, collection, name):
    with bpy.data.libraries.load(path, link=True) as (_, into):
        setattr(into, collection, [name])
    return getattr(into, collection)[0]


def _linked_world(scene, path):
    scene.world = _linked(path, "worlds", "Sky")
    return "World 'Sky' is linked from library"


def _overridden_world(scene, path):
    override = _linked(path, "worlds", "Sky").override_create(remap_local_usages=True)
    if override is None:
        pytest.skip("this Blender makes no library override of a world")
    scene.world = override
    return "World 'Sky' is a library override of"


def _linked_group(scene, path):
    world, texture, _ = environment_world(scene, generated_image("sky", probe_rgb()))
    tree = world.node_tree
    node = tree.nodes.new("ShaderNodeGroup")
    node.node_tree = _linked(path, "node_groups", "Turn")
    tree.links.new(tree.nodes.new("ShaderNodeTexCoord").outputs["Generated"], node.inputs[0])
    tree.links.new(node.outputs[0], texture.inputs["Vector"])
    return "Node group 'Turn' is linked from library"


@pytest.mark.parametrize("link, build", [(_linked_world, _library_world), (_overridden_world, _library_world),
                                         (_linked_group, _library_group)])
def test_a_linked_world_is_refused_and_nothing_changes(empty_file, tmp_path, link, build):
    path = library_file(tmp_path, build)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    message = link(scene, path)
    before = scene_state(scene), sorted(scene.world.keys())
    with pytest.raises(RuntimeError) as raised:
        bpy.ops.world.median_cut_lights(count=COUNT)
    assert str(raised.value).strip() == (
        f"Error: {message} '{path}', which keeps none of the nodes Create Lights adds when the file is saved: "
        "make it local (Outliner: right-click it > Make Local) or create the lights in the library's own file")
    assert (scene_state(scene), sorted(scene.world.keys())) == before


def test_a_linked_world_that_needs_no_edit_gives_lamps(empty_file, tmp_path):
    """Lamps beside the world's own light, of a world no rig can follow: nothing in the world changes."""
    def two_images():
        world = _library_world()[0]
        tree = world.node_tree
        second = tree.nodes.new("ShaderNodeTexEnvironment")
        second.image = generated_image("other", probe_rgb(seed=9))
        second.image.pack()
        background = tree.nodes.new("ShaderNodeBackground")
        tree.links.new(second.outputs["Color"], background.inputs["Color"])
        mix = tree.nodes.new("ShaderNodeAddShader")
        tree.links.new(tree.nodes["Background"].outputs[0], mix.inputs[0])
        tree.links.new(background.outputs[0], mix.inputs[1])
        tree.links.new(mix.outputs[0], tree.nodes["World Output"].inputs["Surface"])
        return [world]

    path = library_file(tmp_path, two_images)
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    _linked_world(scene, path)
    before = world_tree_snapshot(scene.world)
    assert bpy.ops.world.median_cut_lights(count=COUNT, hide_world_lighting=False) == {"FINISHED"}
    assert len(constellation_lamps(find_constellation(scene))) == COUNT and RIG_NAME not in bpy.data.objects
    assert world_tree_snapshot(scene.world) == before
