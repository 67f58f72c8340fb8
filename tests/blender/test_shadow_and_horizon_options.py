"""The operator's Energy Spread shadows and horizon split, checked against the probe's own pixels."""

import bpy
import numpy as np
import pytest
from mathutils import Euler, Vector

from addon.blender.lamps import COLLECTION_NAME, LAMP_KEY, constellation_document
from tests.exr_files import write_exr

from .worlds import add_mapping, environment_world


def lamps(scene):
    bpy.context.view_layer.update()  # the rig's drivers turn the lamps
    return sorted((obj for obj in bpy.data.collections[COLLECTION_NAME].objects if LAMP_KEY in obj),
                  key=lambda obj: obj[LAMP_KEY])


def pixel_directions(height, width):
    """Unit directions of pixel centres, row 0 at the top, as Cycles' equirectangular lookup has them."""
    theta = np.pi * (np.arange(height) + 0.5) / height
    phi = np.pi - 2.0 * np.pi * (np.arange(width) + 0.5) / width
    return np.stack(np.broadcast_arrays(np.sin(theta)[:, None] * np.cos(phi), np.sin(theta)[:, None] * np.sin(phi),
                                        np.cos(theta)[:, None]), axis=-1)


@pytest.fixture
def sky(tmp_path):
    """A dim sky with two bright patches and a brighter ground band, 32 x 64."""
    rng = np.random.default_rng(12)
    rgb = rng.random((32, 64, 3)).astype(np.float32) * 0.2
    rgb[5:7, 10:13] = 40.0
    rgb[20:23, 40:50] = 3.0
    return rgb, write_exr(tmp_path / "sky.exr", rgb)


def test_spread_shadows_are_the_cone_of_each_regions_mean_cosine(empty_file, sky):
    rgb, path = sky
    environment_world(empty_file, path)
    assert bpy.ops.world.median_cut_lights(count=8, shadow_softness="SPREAD", angle_scale=0.5) == {"FINISHED"}
    height, width = rgb.shape[:2]
    directions = pixel_directions(height, width)
    energy = (rgb.astype(np.float64) @ (0.2126, 0.7152, 0.0722)) * np.sin(np.pi * (np.arange(height) + 0.5)
                                                                          / height)[:, None]
    document = constellation_document(empty_file)
    assert document["sun_angle_rule"] == {"rule": "spread", "scale": 0.5}
    for lamp, light in zip(lamps(empty_file), document["lights"]):
        x0, y0, x1, y1 = light["region"]
        weights = energy[y0:y1, x0:x1]
        mean_direction = (weights[:, :, None] * directions[y0:y1, x0:x1]).sum(axis=(0, 1)) / weights.sum()
        cone = 2.0 * np.arccos(np.clip(2.0 * np.linalg.norm(mean_direction) - 1.0, -1.0, 1.0))
        assert lamp.data.angle == pytest.approx(min(0.5 * cone, np.pi), rel=1e-5, abs=1e-6)
        assert light["sun_angle"] == pytest.approx(lamp.data.angle, rel=1e-6, abs=1e-7)


def test_the_horizon_split_keeps_every_lamp_on_its_side_through_a_turn_about_z(empty_file, sky):
    rgb, path = sky
    world, texture, _ = environment_world(empty_file, path)
    add_mapping(world, texture, rotation=(0.0, 0.0, np.radians(40.0)))
    assert bpy.ops.world.median_cut_lights(count=16, horizon_split=True) == {"FINISHED"}
    document = constellation_document(empty_file)
    assert document["horizon_split"] is True
    for lamp, light in zip(lamps(empty_file), document["lights"]):
        up = (lamp.matrix_world.to_3x3() @ Vector((0.0, 0.0, 1.0))).z  # the lamp's direction toward the light
        above = light["region"][3] <= rgb.shape[0] // 2
        assert (up > 0) == above, light["region"]


def test_a_tilted_world_gets_no_horizon_split(empty_file, sky):
    _, path = sky
    world, texture, _ = environment_world(empty_file, path)
    add_mapping(world, texture, rotation=tuple(Euler((0.3, 0.0, 0.2))))
    assert bpy.ops.world.median_cut_lights(count=16, horizon_split=True) == {"FINISHED"}
    document = constellation_document(empty_file)
    assert document["horizon_split"] is False and len(lamps(empty_file)) == 16
