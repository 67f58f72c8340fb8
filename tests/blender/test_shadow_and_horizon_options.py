"""The operator's Energy Spread shadows and horizon split, checked against the probe's own pixels."""

import bpy
import numpy as np
import pytest
from mathutils import Euler, Vector

from addon.blender.lamps import COLLECTION_NAME, LAMP_KEY, constellation_document
from tests.exr_files import write_exr

from .render_scene import build_diffuse_scene, configure_cycles, render_pixels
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
    assert bpy.ops.world.median_cut_lights(count=8, shadow_softness="spread", angle_scale=0.5) == {"FINISHED"}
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


def render_world_and_lamps(scene, tmp_path, rgb, runs):
    """The world-lit Cycles render of the tiny diffuse scene under ``rgb``, then one render per
    operator call in ``runs`` ({name: options}); grey (channel-mean) pixels."""
    environment_world(scene, write_exr(tmp_path / "probe.exr", rgb))
    build_diffuse_scene(scene)
    configure_cycles(scene, 64)
    renders = {"world": render_pixels(scene, str(tmp_path), "world").mean(axis=2)}
    for name, options in runs.items():
        assert bpy.ops.world.median_cut_lights(**options) == {"FINISHED"}
        renders[name] = render_pixels(scene, str(tmp_path), name).mean(axis=2)
    return renders


def test_one_spread_sun_casts_the_soft_shadow_of_the_sky_it_stands_for(empty_file, tmp_path):
    """A dim sky with a bright patch 45 x 22 degrees wide, 35 degrees up, as one sun. The world casts
    the sphere's shadow with a wide penumbra; a hard sun makes it sharp, a region-size sun (the whole
    sphere: Blender's widest sun, 180 degrees) washes it out. In the world's penumbra (30-70 % of the
    lit ground) the mean difference, relative to the lit ground, measured 14.7 % hard, 8.6 % region
    and 4.9 % spread (5.3; 46 % region before soft suns got their cone's mean cosine)."""
    rgb = np.full((64, 128, 3), 0.02, np.float32)
    rgb[12:20, 56:72] = 30.0
    renders = render_world_and_lamps(empty_file, tmp_path, rgb, {
        softness: {"count": 1, "shadow_softness": softness} for softness in ("hard", "region", "spread")})
    lit = np.percentile(renders["world"], 95)
    penumbra = (renders["world"] > 0.3 * lit) & (renders["world"] < 0.7 * lit)
    assert penumbra.sum() > 50
    error = {name: np.abs(renders[name] - renders["world"])[penumbra].mean() / lit for name in ("hard", "region",
                                                                                                 "spread")}
    assert error["spread"] < 0.09 and error["spread"] < 0.6 * error["hard"] and error["spread"] < error["region"], error


def test_a_horizon_split_keeps_sky_light_above_the_ground(empty_file, tmp_path):
    """A dim uniform sky (0.2) over a bright band just below the horizon (50, 4 rows), black below it.
    Four median-cut regions straddle the horizon; each light sits at its energy's mean, which the band
    pulls below the horizon, so no lamp lights the ground (measured: 0.0 of the world's mean). Cut at
    the horizon, the sky keeps a lamp of its own above the ground (measured 1.13 of the world's: one
    lamp at the zenith for the whole sky gives 2 pi 0.2 where the sky gives pi 0.2, softened by the
    three band lamps that light the ground not at all)."""
    rgb = np.full((64, 128, 3), 0.2, np.float32)
    rgb[32:36] = 50.0
    rgb[36:] = 0.0
    renders = render_world_and_lamps(empty_file, tmp_path, rgb, {
        "straddling": {"count": 4}, "split": {"count": 4, "horizon_split": True}})
    world = renders["world"].mean()
    assert renders["straddling"].mean() < 0.05 * world
    assert 0.8 * world < renders["split"].mean() < 1.4 * world


def test_a_soft_sun_brings_its_regions_light_not_more(empty_file, tmp_path):
    """A uniform cap 40 degrees around the zenith over a black ground, as one sun. Blender keeps a sun's
    Strength as the irradiance at normal incidence whatever its angle; the open ground (normal up, the
    cap's axis) gets the cap's sum E cos theta = sum E (1 + cos 40) / 2, 0.883 of its energy sum E.
    A hard sun of Strength sum E gives the ground all of sum E (a point light's error, +13 %); the
    spread cone (the cap itself) gives the world's light when its Strength is sum E times the cone's
    mean cosine, and 13 % too much when it is sum E."""
    height = 64
    theta = np.pi * (np.arange(height) + 0.5) / height
    rgb = np.zeros((height, 2 * height, 3), np.float32)
    rgb[theta < np.radians(40.0)] = 5.0
    renders = render_world_and_lamps(empty_file, tmp_path, rgb, {
        softness: {"count": 1, "shadow_softness": softness} for softness in ("hard", "spread")})
    open_ground = renders["world"] > 0.9 * np.percentile(renders["world"], 90)
    assert open_ground.mean() > 0.3
    ratio = {name: renders[name][open_ground].mean() / renders["world"][open_ground].mean() for name in ("hard",
                                                                                                         "spread")}
    assert ratio["spread"] == pytest.approx(1.0, abs=0.03), ratio
    assert ratio["hard"] == pytest.approx(2.0 / (1.0 + np.cos(np.radians(40.0))), abs=0.03), ratio
