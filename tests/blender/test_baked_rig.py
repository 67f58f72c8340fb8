"""The rig of a baked world whose direction enters through one chain of Mapping nodes: turning the chain
and changing the Background strength move the lamps as a fresh Create Lights would, with no new bake."""

import math

import bpy
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mathutils import Euler, Vector

from addon.blender import world_bake
from addon.blender.lamps import constellation_document, constellation_lamps, find_constellation
from addon.blender.operators import create_lights
from addon.blender.rig import ROTATION_OFFSET, baked_world_problem, find_rig, rig_status
from addon.blender.world_bake import BakeSettings, world_state_key

from .worlds import new_world, world_tree_snapshot

TINY = BakeSettings(width=128, height=64, samples=1, strips=2)
START = (0.3, -0.2, 0.5)  # the Mapping's rotation when the lamps are made
ANGLES = st.tuples(*[st.floats(-math.pi, math.pi, allow_nan=False)] * 3)
DISC_SKY = "NISHITA" if bpy.app.version < (5, 0, 0) else "SINGLE_SCATTERING"


@pytest.fixture(autouse=True)
def tiny_bakes(monkeypatch):
    """Create Lights bakes at 128 x 64 (its default is 1024 x 512)."""
    monkeypatch.setattr(create_lights, "BakeSettings", lambda: TINY)
    world_bake.clear_cache()
    yield
    world_bake.clear_cache()


def mapped_world(scene, texture_type, rotation=START, sky_type="PREETHAM"):
    """Texture Coordinate Generated -> Mapping -> ``texture_type`` (a Sky Texture of ``sky_type``) -> (Fac + 0.25
    for a gradient) -> Background."""
    world = new_world(scene)
    tree = world.node_tree
    coordinates, mapping = tree.nodes.new("ShaderNodeTexCoord"), tree.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = rotation
    texture = tree.nodes.new(texture_type)
    if texture_type == "ShaderNodeTexSky":
        texture.sky_type = sky_type
    tree.links.new(coordinates.outputs["Generated"], mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], texture.inputs[0])
    background = tree.nodes["Background"]
    if texture_type == "ShaderNodeTexGradient":
        lift = tree.nodes.new("ShaderNodeMath")
        lift.operation = "ADD"
        lift.inputs[1].default_value = 0.25
        tree.links.new(texture.outputs["Fac"], lift.inputs[0])
        tree.links.new(lift.outputs[0], background.inputs["Color"])
    else:
        tree.links.new(texture.outputs["Color"], background.inputs["Color"])
    return world, mapping, texture, background


def lamp_state(scene):
    """(directions, energies) of the constellation's lamps as evaluated now, in lamp order."""
    bpy.context.view_layer.update()
    lamps = constellation_lamps(find_constellation(scene))
    directions = np.array([(lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))).normalized() for lamp in lamps])
    return directions, np.array([lamp.data.energy for lamp in lamps])


def turned(directions, before, after):
    """World directions of lamps made under Mapping rotation ``before``, seen under ``after``: a POINT
    Mapping looks up R d, so a direction's image point R_before d is found at R_after^T R_before d."""
    turn = np.array(Euler(after, "XYZ").to_matrix()).T @ np.array(Euler(before, "XYZ").to_matrix())
    return directions @ turn.T


def degrees_between(a, b):
    return math.degrees(math.acos(min(1.0, float(np.dot(a, b)))))


@settings(max_examples=3, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rotation=ANGLES)
def test_turning_the_mapping_turns_the_lamps_as_a_fresh_create_lights(empty_file, rotation):
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    world_bake.clear_cache()
    scene = bpy.context.scene
    world, mapping, _, _ = mapped_world(scene, "ShaderNodeTexGradient")
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    made, energies = lamp_state(scene)
    key = world_state_key(world, TINY)
    mapping.inputs["Rotation"].default_value = rotation
    following, following_energies = lamp_state(scene)
    np.testing.assert_allclose(following, turned(made, START, rotation), atol=1e-5)
    np.testing.assert_allclose(following_energies, energies, rtol=1e-6)
    assert world_state_key(world, TINY) == key and baked_world_problem(scene) == "" and rig_status(scene).problem == ""

    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    world_bake.clear_cache()
    mapped_world(bpy.context.scene, "ShaderNodeTexGradient", rotation)
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    fresh, fresh_energies = lamp_state(bpy.context.scene)
    np.testing.assert_allclose(following, fresh, atol=1e-4)
    np.testing.assert_allclose(following_energies, fresh_energies, rtol=1e-4)


def test_doubled_strength_doubles_the_lamps_and_a_turn_makes_no_new_bake(empty_file):
    world, mapping, texture, background = mapped_world(empty_file, "ShaderNodeTexGradient")
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    _, energies = lamp_state(empty_file)
    key = world_state_key(world, TINY)
    background.inputs["Strength"].default_value = 2.0
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, 1.0)
    _, doubled = lamp_state(empty_file)
    np.testing.assert_allclose(doubled, 2.0 * energies, rtol=1e-6)
    assert world_state_key(world, TINY) == key and baked_world_problem(empty_file) == ""
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    assert constellation_document(empty_file)["blender"]["bake"]["cached"]  # the rig's turn: no new bake
    np.testing.assert_allclose(lamp_state(empty_file)[1], doubled, rtol=1e-4)
    rig = find_rig(find_constellation(empty_file))
    before = lamp_state(empty_file)[0]
    rig[ROTATION_OFFSET] = 0.7
    rig.update_tag()
    about_z = np.array(Euler((0.0, 0.0, 0.7), "XYZ").to_matrix())
    np.testing.assert_allclose(lamp_state(empty_file)[0], before @ about_z.T, atol=1e-5)
    assert world_state_key(world, TINY) == key and rig_status(empty_file).problem == ""
    texture.gradient_type = "QUADRATIC"  # any other input still asks for Update
    assert world_state_key(world, TINY) != key
    assert "has changed since it was baked" in baked_world_problem(empty_file)


@pytest.mark.parametrize("sky_type", ["PREETHAM", "HOSEK_WILKIE"])
def test_a_sky_behind_a_mapping_turns_its_sun_lamp(empty_file, sky_type):
    """The sky models whose Vector input a Mapping feeds: the sun lamp (the brightest) turns with the Mapping."""
    world, mapping, sky, _ = mapped_world(empty_file, "ShaderNodeTexSky", sky_type=sky_type)
    sky.sun_elevation, sky.sun_rotation = math.radians(20.0), math.radians(40.0)
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    made, energies = lamp_state(empty_file)
    sun = made[int(np.argmax(energies))]
    rotation = (0.1, -0.4, 2.0)
    mapping.inputs["Rotation"].default_value = rotation
    following, following_energies = lamp_state(empty_file)
    assert degrees_between(following[int(np.argmax(following_energies))], turned(sun, START, rotation)) < 0.5
    world_bake.clear_cache()
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    assert not constellation_document(empty_file)["blender"]["bake"]["cached"]
    fresh, fresh_energies = lamp_state(empty_file)
    assert degrees_between(following[int(np.argmax(following_energies))], fresh[int(np.argmax(fresh_energies))]) < 0.5


def test_no_rig_without_a_single_chain(empty_file):
    """A disc sky ignores its Vector input, and a second texture taking the direction unmapped is outside the
    chain: no rig."""
    world, _, sky, _ = mapped_world(empty_file, "ShaderNodeTexSky", sky_type=DISC_SKY)
    assert world_bake.followed_chain(world) is None
    world, mapping, texture, background = mapped_world(empty_file, "ShaderNodeTexGradient")
    assert world_bake.followed_chain(world) is not None
    noise = world.node_tree.nodes.new("ShaderNodeTexNoise")
    world.node_tree.links.new(world.node_tree.nodes["Texture Coordinate"].outputs["Generated"], noise.inputs["Vector"])
    world.node_tree.links.new(noise.outputs["Fac"], background.inputs["Strength"])
    assert world_bake.followed_chain(world) is None
    assert bpy.ops.world.median_cut_lights(count=4) == {"FINISHED"}
    assert rig_status(empty_file) is None


def test_bake_lights_keeps_a_baked_worlds_lamps_as_they_are_now_and_clear_restores_the_world(empty_file):
    """Bake Lights on the rig of a baked world: plain lamps with the turned directions and doubled energies
    the rig gave them, no rig and no drivers; they stay put when the world turns again."""
    world, mapping, _, background = mapped_world(empty_file, "ShaderNodeTexGradient")
    before = world_tree_snapshot(world)
    assert bpy.ops.world.median_cut_lights(count=8) == {"FINISHED"}
    made, energies = lamp_state(empty_file)
    rotation = (-0.6, 0.4, 1.9)
    mapping.inputs["Rotation"].default_value = rotation
    background.inputs["Strength"].default_value = 2.0
    assert bpy.ops.world.median_cut_lights_bake() == {"FINISHED"}
    assert find_rig(find_constellation(empty_file)) is None and rig_status(empty_file) is None
    lamps = constellation_lamps(find_constellation(empty_file))
    assert len(lamps) == 8 and all(lamp.parent is None and lamp.data.animation_data is None for lamp in lamps)
    baked, baked_energies = lamp_state(empty_file)
    np.testing.assert_allclose(baked, turned(made, START, rotation), atol=1e-5)
    np.testing.assert_allclose(baked_energies, 2.0 * energies, rtol=1e-6)
    mapping.inputs["Rotation"].default_value = START
    np.testing.assert_allclose(lamp_state(empty_file)[0], baked, atol=1e-7)
    assert bpy.ops.world.median_cut_lights_clear() == {"FINISHED"}
    assert [obj.name for obj in bpy.data.objects] == []
    background.inputs["Strength"].default_value = 1.0
    after = world_tree_snapshot(world)
    assert after == before
