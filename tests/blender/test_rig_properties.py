"""The rigged lamps as Blender evaluates them carry the light list exactly: over Background
strengths of twelve decades, any light count, any Mapping rotation and the rig's controls; and
Export and Bake of the same constellation give the same lights.

Expected values come from the core's extract_lights on the same pixels (times the Background
strength), Cycles' Mapping convention through mathutils' Euler matrices, and the cone's mean
cosine (1 + cos(angle / 2)) / 2, never from the rig. Every example starts from an empty file of
its own (the empty_file fixture runs once per test, not per example).
"""

import math
import os
import tempfile

import bpy
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mathutils import Euler, Matrix, Vector

from addon.blender.lamps import constellation_document, constellation_lamps, find_constellation
from addon.blender.rig import INTENSITY, ROTATION_OFFSET, find_rig
from addon.core.extract import extract_lights
from addon.core.light_list import read_light_list
from addon.core.lights import sun_angle
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels

from .worlds import add_mapping, environment_world, generated_image

Z = Vector((0.0, 0.0, 1.0))
RELATIVE = 1e-6
# a Blender example per call is a fresh file, a Create Lights and its checks: keep them few and small
BLENDER_EXAMPLES = settings(max_examples=12, deadline=None,
                            suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
# rotations Blender must not snap: near 0 and 1 radian (a new driver's default keys) and anywhere else
ANGLES = st.one_of(st.floats(-math.pi, math.pi), st.floats(-3e-4, 3e-4),
                   st.floats(0.9997, 1.0003), st.floats(-1.0003, -0.9997))


def random_probe(height, seed):
    """A 2:1 probe of random positive radiance with one hot spot, so that regions differ in size."""
    rng = np.random.default_rng(seed)
    rgb = (rng.random((height, 2 * height, 3)) ** 3 + 1e-3).astype(np.float32)
    row, column = rng.integers(0, height), rng.integers(0, 2 * height)
    rgb[row, column] += 40.0
    return rgb


def fresh_world(rgb, strength=1.0, rotation=None, vector_type="POINT"):
    """A new empty file whose world shows ``rgb`` at Background ``strength``, through a Mapping of
    ``rotation`` (radians) when given."""
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    scene = bpy.context.scene
    world, texture, _ = environment_world(scene, generated_image("probe", rgb), strength=strength)
    if rotation is not None:
        add_mapping(world, texture, rotation=rotation, vector_type=vector_type)
    return scene, world


def lookup_matrix(rotation, vector_type):
    """Cycles' Mapping lookup (world -> image) of an XYZ Euler ``rotation``: R for POINT, R^-1 for TEXTURE."""
    turn = Euler(tuple(rotation), "XYZ").to_matrix()
    return turn if vector_type == "POINT" else turn.inverted()


def evaluated_lamps(scene):
    """(energy, colour, direction toward the light, angle) of each lamp as the depsgraph has it now."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    depsgraph.update()
    seen = []
    for lamp in constellation_lamps(find_constellation(scene)):
        evaluated = lamp.evaluated_get(depsgraph)
        seen.append((evaluated.data.energy, tuple(evaluated.data.color),
                     tuple((evaluated.matrix_world.to_3x3() @ Z).normalized()), evaluated.data.angle))
    return seen


def expected_lights(rgb, count, strength, lookup=None, softness="hard", factor=1.0):
    """(sun strength, colour, direction, angle) of each light, from the core on the unrotated image:
    strength and factor scale the irradiance, the lookup turns the directions back to the world."""
    lights = extract_lights(prepare_radiance(rgb), count).lights
    inverse = Matrix.Identity(3) if lookup is None else lookup.inverted()
    expected = []
    for light in lights:
        angle = sun_angle(light, softness)
        energy = strength * factor * light.strength * (1.0 + math.cos(angle / 2.0)) / 2.0
        expected.append((energy, light.color, tuple((inverse @ Vector(light.direction)).normalized()), angle))
    return expected


def assert_same_lights(seen, expected):
    assert len(seen) == len(expected)
    energies, colors, directions, angles = (np.array([light[k] for light in seen]) for k in range(4))
    want = [np.array([light[k] for light in expected]) for k in range(4)]
    assert np.all(energies > 0.0), f"{np.sum(energies <= 0.0)} of {len(seen)} lamps have no energy"
    np.testing.assert_allclose(energies, want[0], rtol=RELATIVE, atol=0.0)
    np.testing.assert_allclose(colors, want[1], rtol=RELATIVE, atol=1e-7)
    np.testing.assert_allclose(directions, want[2], rtol=0.0, atol=RELATIVE)
    np.testing.assert_allclose(angles, want[3], rtol=RELATIVE, atol=0.0)


def exported_and_baked(scene):
    """The lights Export writes (as (strength, colour, direction)) and the lamps Bake leaves."""
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "lights.json")
        assert bpy.ops.world.median_cut_lights_export(filepath=path) == {"FINISHED"}
        document = read_light_list(path)
    exported = [(light["sun_strength"], tuple(light["color"]), tuple(light["direction"]), light["sun_angle"])
                for light in document["lights"]]
    assert bpy.ops.world.median_cut_lights_bake() == {"FINISHED"}
    assert all(lamp.data.animation_data is None for lamp in constellation_lamps(find_constellation(scene)))
    return exported, evaluated_lamps(scene)


@BLENDER_EXAMPLES
@given(strength=st.floats(-8.0, 4.0).map(lambda decade: 10.0 ** decade), count=st.integers(1, 64),
       softness=st.sampled_from(["hard", "region", "spread"]), seed=st.integers(0, 2 ** 16))
def test_lamps_carry_the_light_list_at_any_background_strength(strength, count, softness, seed):
    rgb = random_probe(16, seed)
    scene, _ = fresh_world(rgb, strength)
    assert bpy.ops.world.median_cut_lights(count=count, shadow_softness=softness) == {"FINISHED"}
    expected = expected_lights(rgb, count, np.float32(strength), softness=softness)
    assert_same_lights(evaluated_lamps(scene), expected)
    document = constellation_document(scene)
    assert_same_lights([(light["sun_strength"], light["color"], light["direction"], light["sun_angle"])
                        for light in document["lights"]], expected)
    exported, baked = exported_and_baked(scene)
    assert_same_lights(exported, expected)
    assert_same_lights(baked, expected)


@settings(BLENDER_EXAMPLES, max_examples=6)
@given(count=st.one_of(st.integers(1, 4096), st.sampled_from([3, 1000, 4095, 4096])), seed=st.integers(0, 2 ** 16))
def test_lamps_carry_the_light_list_at_any_count(count, seed):
    rgb = random_probe(64, seed)  # 8192 pixels: room for 4096 regions
    scene, _ = fresh_world(rgb, 0.3)
    assert bpy.ops.world.median_cut_lights(count=count) == {"FINISHED"}
    expected = expected_lights(rgb, count, np.float32(0.3))
    assert_same_lights(evaluated_lamps(scene), expected)
    exported, baked = exported_and_baked(scene)
    assert_same_lights(exported, expected)
    assert_same_lights(baked, expected)


@settings(BLENDER_EXAMPLES, max_examples=10)
@given(rotation=st.tuples(ANGLES, ANGLES, ANGLES), vector_type=st.sampled_from(["POINT", "TEXTURE"]),
       offset=ANGLES, intensity=st.one_of(st.floats(0.9997, 1.0003), st.floats(1e-6, 4.0)),
       seed=st.integers(0, 2 ** 16))
def test_lamps_follow_any_mapping_rotation_and_the_rig_controls(rotation, vector_type, offset, intensity, seed):
    rgb = random_probe(16, seed)
    scene, world = fresh_world(rgb, 0.5, rotation=rotation, vector_type=vector_type)
    assert bpy.ops.world.median_cut_lights(count=12) == {"FINISHED"}
    rig = find_rig(find_constellation(scene))
    rig[ROTATION_OFFSET], rig[INTENSITY] = offset, intensity
    rig.update_tag()
    node = world.node_tree.nodes["Mapping"]
    # the world now looks up lookup(Rz(-offset) w): the lamps turn by +offset about world Z
    lookup = lookup_matrix(node.inputs["Rotation"].default_value, vector_type) @ Matrix.Rotation(-offset, 3, "Z")
    expected = expected_lights(rgb, 12, np.float32(0.5), lookup=lookup, factor=np.float32(intensity))
    assert_same_lights(evaluated_lamps(scene), expected)
    exported, baked = exported_and_baked(scene)
    assert_same_lights(exported, expected)
    assert_same_lights(baked, expected)


def forest_lamps(scene, bundled_probe, strength, count):
    path = bundled_probe("forest.exr")
    environment_world(scene, path, strength=strength)
    assert bpy.ops.world.median_cut_lights(count=count) == {"FINISHED"}
    lights = extract_lights(prepare_radiance(read_probe_pixels(path)), count, strength_scale=strength).lights
    return evaluated_lamps(scene), lights


@pytest.mark.parametrize("strength, count", [(0.001, 256), (1.0, 4096)])
def test_dim_forest_lamps_keep_their_energy(empty_file, bundled_probe, strength, count):
    """Blender's bundled forest at a night's strength 0.001 (every lamp was switched off), and at
    strength 1 with 4096 lamps (6 were)."""
    seen, lights = forest_lamps(empty_file, bundled_probe, strength, count)
    np.testing.assert_allclose([energy for energy, *_ in seen], [light.strength for light in lights],
                               rtol=RELATIVE, atol=0.0)
    assert all(energy > 0.0 for energy, *_ in seen)


def test_dim_regions_of_a_real_probe_keep_their_energy(empty_file, shared_probe):
    """The 256 x 128 Grace probe at strength 1: 22 of its 256 lamps were switched off."""
    path = shared_probe("probulator/grace.hdr")
    environment_world(empty_file, path)
    assert bpy.ops.world.median_cut_lights(count=256) == {"FINISHED"}
    lights = extract_lights(prepare_radiance(read_probe_pixels(path)), 256).lights
    energies = [energy for energy, *_ in evaluated_lamps(empty_file)]
    np.testing.assert_allclose(energies, [light.strength for light in lights], rtol=RELATIVE, atol=0.0)
    assert sum(energy == 0.0 for energy in energies) == sum(light.strength == 0.0 for light in lights)
