"""The operator's fit method: lamps fitted to the world's irradiance, exported and following the world."""

import bpy
import numpy as np
import pytest
from mathutils import Euler, Vector

from addon.blender.lamps import COLLECTION_NAME, LAMP_KEY, constellation_document
from addon.core.irradiance import ProbeIrradiance, irradiance_error
from addon.core.light_list import light_set_from_document
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels

from .worlds import add_mapping, environment_world


def lamps(scene):
    collection = bpy.data.collections[COLLECTION_NAME]
    return sorted((obj for obj in collection.objects if LAMP_KEY in obj), key=lambda obj: obj[LAMP_KEY])


def lamp_direction(lamp):
    """The direction toward the light: a sun shines along its -Z axis."""
    return np.array(lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0)))


def pixel_total(path):
    pixels = prepare_radiance(read_probe_pixels(path)).astype(np.float64)
    height, width = pixels.shape[:2]
    solid_angle = (2 * np.pi / width) * (np.pi / height) * np.sin(np.pi * (np.arange(height) + 0.5) / height)
    return (pixels * solid_angle[:, None, None]).sum(axis=(0, 1))


def test_fit_lamps_keep_the_world_s_light_and_beat_eight_variance_lamps(empty_file, bundled_probe):
    path = bundled_probe("forest.exr")
    environment_world(empty_file, path)
    probe = ProbeIrradiance(prepare_radiance(read_probe_pixels(path)))
    errors = {}
    for method in ("variance", "fit"):
        assert bpy.ops.world.median_cut_lights(count=8, method=method) == {"FINISHED"}
        document = constellation_document(empty_file)
        assert document["method"] == method and len(lamps(empty_file)) == 8
        total = sum(lamp.data.energy * np.array(lamp.data.color) for lamp in lamps(empty_file))
        np.testing.assert_allclose(total, pixel_total(path), rtol=1e-5)  # the lamps hold single precision
        errors[method] = irradiance_error(probe, light_set_from_document(document))["rms"]
    # forest, measured: 5.85 % for 8 variance lamps and 2.16 % fitted (0.37 times)
    assert errors["fit"] < 0.6 * errors["variance"]


def test_fit_lamps_follow_a_turn_of_the_world(empty_file, bundled_probe):
    world, texture, _ = environment_world(empty_file, bundled_probe("city.exr"))
    mapping = add_mapping(world, texture, rotation=(0.0, 0.0, 0.0))
    assert bpy.ops.world.median_cut_lights(count=4, method="fit") == {"FINISHED"}
    plain = [lamp_direction(lamp) for lamp in lamps(empty_file)]
    turn = (0.3, -0.6, 1.9)
    mapping.inputs["Rotation"].default_value = turn
    empty_file.frame_set(empty_file.frame_current)  # the rig's drivers follow
    to_world = np.linalg.inv(np.array(Euler(turn, "XYZ").to_matrix()))  # lookup = R world
    for lamp, direction in zip(lamps(empty_file), plain):
        np.testing.assert_allclose(lamp_direction(lamp), to_world @ direction, atol=1e-5)


def test_fit_lamps_are_made_without_a_horizon_split_and_say_so(empty_file, bundled_probe, capfd):
    environment_world(empty_file, bundled_probe("forest.exr"))
    assert bpy.ops.world.median_cut_lights(count=4, method="fit", horizon_split=True) == {"FINISHED"}
    assert constellation_document(empty_file)["horizon_split"] is False
    captured = capfd.readouterr()
    assert "No horizon split: the Fit method places its lamps freely" in captured.out + captured.err


def test_more_fit_lamps_than_the_fit_places_is_an_error_that_leaves_no_lamps(empty_file, bundled_probe):
    environment_world(empty_file, bundled_probe("forest.exr"))
    with pytest.raises(RuntimeError, match="at most 64 lights, got 65"):
        bpy.ops.world.median_cut_lights(count=65, method="fit")
    assert COLLECTION_NAME not in bpy.data.collections
