"""Cycles renders of a small diffuse scene: the world's lighting against its constellation's.

48 x 48 pixels, 32 samples, CPU, fixed seed, no denoising or adaptive sampling; every render
takes a few seconds. The camera sees only the ground and the sphere, so the sky itself
(which stays visible to the camera either way) does not dilute the comparison.
"""

import bpy
import numpy as np
import pytest

from .render_scene import build_diffuse_scene, configure_cycles, ground_pixel, render_pixels
from tests.exr_files import write_exr

from .worlds import add_mapping, environment_world

SAMPLES = 32
TOLERANCE = {64: 0.03, 256: 0.015}


def world_and_lamp_means(scene, tmp_path, counts):
    """Mean pixel value lit by the world, then by each constellation size in ``counts``."""
    build_diffuse_scene(scene)
    configure_cycles(scene, SAMPLES)
    means = {"world": float(render_pixels(scene, str(tmp_path), "world").mean())}
    for count in counts:
        bpy.ops.world.median_cut_lights(count=count)
        means[count] = float(render_pixels(scene, str(tmp_path), f"lights_{count}").mean())
    print({key: round(value, 5) for key, value in means.items()})
    return means


def assert_agreement(means):
    for count, tolerance in TOLERANCE.items():
        assert means[count] == pytest.approx(means["world"], rel=tolerance), f"{count} lights"


def test_constellation_matches_the_world(empty_file, bundled_probe, tmp_path):
    environment_world(empty_file, bundled_probe("forest.exr"))
    assert_agreement(world_and_lamp_means(empty_file, tmp_path, TOLERANCE))


def block_means(pixels, blocks=4):
    """Mean brightness of each of blocks x blocks tiles of a render: where the light falls, not only how much."""
    size = pixels.shape[0] // blocks
    return pixels.mean(axis=2).reshape(blocks, size, blocks, size).mean(axis=(1, 3))


def test_constellation_matches_a_world_turned_about_every_axis(empty_file, bundled_probe, tmp_path):
    """forest.exr through a Mapping rotation of (25, -40, 70) degrees. Measured (32 spp, seeds 0 and 1):
    noise 0.10 % of the mean and 1.1 % in the worst 12 x 12-pixel tile; 64 lamps off by 0.50 % and
    2.7 %, 256 lamps by 0.03 % and 1.0 %. The bounds are 1.5 % / 4 % and 0.5 % / 2 %. The same world
    turned by (25, +40, 70) - the lamps of a Y-rotation sign error - is 35 % and 49 % off."""
    world, texture, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    mapping = add_mapping(world, texture, rotation=np.radians((25.0, -40.0, 70.0)))
    build_diffuse_scene(empty_file)
    configure_cycles(empty_file, SAMPLES)
    renders = {"world": render_pixels(empty_file, str(tmp_path), "world")}
    for count in (64, 256):
        bpy.ops.world.median_cut_lights(count=count)
        renders[count] = render_pixels(empty_file, str(tmp_path), f"lights_{count}")
    bpy.ops.world.median_cut_lights_clear()
    mapping.inputs["Rotation"].default_value = np.radians((25.0, 40.0, 70.0))
    renders["y flipped"] = render_pixels(empty_file, str(tmp_path), "y_flipped")
    world_tiles = block_means(renders["world"])

    def errors(name):
        tiles = np.abs(block_means(renders[name]) - world_tiles).max() / world_tiles.mean()
        return abs(renders[name].mean() / renders["world"].mean() - 1.0), tiles

    print({name: errors(name) for name in (64, 256, "y flipped")})
    assert errors(64)[0] < 0.015 and errors(64)[1] < 0.04
    assert errors(256)[0] < 0.005 and errors(256)[1] < 0.02
    assert min(errors("y flipped")) > 0.2


def test_world_in_reflections_is_not_counted_twice(empty_file, bundled_probe, tmp_path):
    """With keep_glossy the world lights a glossy sphere's reflections and the lamps only its
    diffuse part: the render agrees with the world's, where lamps that also reflected would add."""
    environment_world(empty_file, bundled_probe("sunset.exr"))
    build_diffuse_scene(empty_file)
    sphere = bpy.data.objects["Sphere"]
    material = bpy.data.materials.new("Glossy")
    if bpy.app.version < (5, 0, 0):
        material.use_nodes = True  # always on (and deprecated) from Blender 5
    shader = material.node_tree.nodes["Principled BSDF"]
    shader.inputs["Roughness"].default_value = 0.3
    shader.inputs["Metallic"].default_value = 1.0
    sphere.data.materials.append(material)
    configure_cycles(empty_file, SAMPLES)
    world = render_pixels(empty_file, str(tmp_path), "world").mean()
    bpy.ops.world.median_cut_lights(count=64, keep_glossy=True)
    assert not any(lamp.visible_glossy for lamp in bpy.data.objects if lamp.type == "LIGHT")
    split = render_pixels(empty_file, str(tmp_path), "split").mean()
    bpy.ops.world.median_cut_lights(count=64, keep_glossy=False)
    assert all(lamp.visible_glossy for lamp in bpy.data.objects if lamp.type == "LIGHT")
    assert split == pytest.approx(world, rel=0.03)


def test_single_bright_spot_casts_the_shadow_away_from_it(empty_file, tmp_path):
    # A probe with ambient 0.02 and a small bright patch at azimuth 0 (+X), 45 degrees up:
    # the sphere's shadow falls on the -X side of the ground.
    height, width = 32, 64
    rgb = np.full((height, width, 3), 0.02, np.float32)
    rgb[7:9, 31:33] = 2000.0  # rows 7-8 are 45 degrees up, columns 31-32 straddle the image centre (+X)
    environment_world(empty_file, write_exr(tmp_path / "spot.exr", rgb))
    build_diffuse_scene(empty_file)
    configure_cycles(empty_file, SAMPLES)

    shadow_side, lit_side = ground_pixel(empty_file, -1.6), ground_pixel(empty_file, 1.6)
    renders = {"world": render_pixels(empty_file, str(tmp_path), "spot_world")}
    bpy.ops.world.median_cut_lights(count=4)
    renders["lights"] = render_pixels(empty_file, str(tmp_path), "spot_lights")
    for name, pixels in renders.items():
        brightness = pixels.mean(axis=2)
        assert brightness[shadow_side] < 0.3 * brightness[lit_side], name
