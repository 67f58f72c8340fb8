"""EEVEE: the settings a constellation changes are restored exactly, its suns all keep their
shadows, and its renders agree with Cycles'."""

import bpy
import numpy as np
import pytest

from tests.exr_files import write_exr

from .render_scene import RESOLUTION, build_diffuse_scene, configure_cycles, configure_eevee, render_pixels
from .worlds import environment_world, world_tree_snapshot


def eevee_settings(scene):
    eevee, world = scene.eevee, scene.world
    return {"pool": eevee.shadow_pool_size, "scale": round(eevee.shadow_resolution_scale, 6),
            "sun_threshold": round(world.sun_threshold, 6), "sun_shadow": world.use_sun_shadow,
            "light_tree": scene.cycles.use_light_tree}


def test_create_and_clear_change_and_restore_every_render_setting_they_touch(empty_file, bundled_probe):
    world, _, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    assert empty_file.cycles.use_light_tree  # Blender's default
    empty_file.eevee.shadow_pool_size = "256"
    empty_file.eevee.shadow_resolution_scale = 0.9
    world.sun_threshold, world.use_sun_shadow = 3.5, False
    before = eevee_settings(empty_file), world_tree_snapshot(world)
    assert bpy.ops.world.median_cut_lights(count=64) == {"FINISHED"}
    # 64 suns: the user's 256 MB hold 1024 pages, but at 0.5 (the sharpest the pool is kept for) a sun
    # needs 30 (1920 pages); 512 MB hold 2048: the pool goes up to 512 and the user's 0.9 down to 0.5
    assert eevee_settings(empty_file) == {"pool": "512", "scale": 0.5, "sun_threshold": 0.0, "sun_shadow": False,
                                          "light_tree": False}  # Automatic: the lamps do all the lighting
    assert all(obj.data.use_shadow for obj in bpy.data.objects if obj.type == "LIGHT")
    # a re-run starts from the user's settings: 4 suns need 180 pages each at 0.9, and 720 fit the user's 1024
    assert bpy.ops.world.median_cut_lights(count=4, keep_glossy=True) == {"FINISHED"}
    assert eevee_settings(empty_file) == {"pool": "256", "scale": 0.9, "sun_threshold": 0.0, "sun_shadow": False,
                                          "light_tree": True}  # Automatic: the world lights reflections
    for keep_glossy, sampling, tree in ((True, "UNIFORM", False), (False, "LIGHT_TREE", True)):
        result = bpy.ops.world.median_cut_lights(count=4, keep_glossy=keep_glossy, light_sampling=sampling)
        assert result == {"FINISHED"}
        assert empty_file.cycles.use_light_tree is tree
    assert bpy.ops.world.median_cut_lights_clear() == {"FINISHED"}
    assert (eevee_settings(empty_file), world_tree_snapshot(world)) == before


def test_the_world_keeps_its_sun_extraction_when_it_keeps_its_lighting(empty_file, bundled_probe):
    world, _, _ = environment_world(empty_file, bundled_probe("forest.exr"))
    world.sun_threshold = 7.0
    bpy.ops.world.median_cut_lights(count=8, hide_world_lighting=False)
    assert world.sun_threshold == pytest.approx(7.0)


def test_256_suns_keep_their_shadows_in_eevee(empty_file, bundled_probe, tmp_path, capfd):
    """256 hard suns on the grey sphere and ground: EEVEE (1 sample) against Cycles (64 spp, direct light
    only). An overflowing pool leaves tiles without shadow, so light leaks into the shadows: with the
    pool cut to 16 MB the 95th percentile of |EEVEE - Cycles| / mean is 0.185 (4.2) and 0.202 (5.3),
    within the budget 0.069 and 0.067. Blender 5 also says "Shadow buffer full" (4.2 prints nothing)."""
    environment_world(empty_file, bundled_probe("forest.exr"))
    build_diffuse_scene(empty_file)
    assert bpy.ops.world.median_cut_lights(count=256) == {"FINISHED"}
    assert all(obj.data.use_shadow for obj in bpy.data.objects if obj.type == "LIGHT")
    configure_cycles(empty_file, 64)
    empty_file.cycles.max_bounces = 0
    cycles = render_pixels(empty_file, str(tmp_path), "cycles").mean(axis=2)
    configure_eevee(empty_file, 1)
    spread = {}
    for pool in ("budget", "16"):
        if pool != "budget":
            empty_file.eevee.shadow_pool_size = pool
        capfd.readouterr()
        eevee = render_pixels(empty_file, str(tmp_path), f"eevee-{pool}").mean(axis=2)
        overflowed = "Shadow buffer full" in "".join(capfd.readouterr())
        spread[pool] = np.percentile(np.abs(eevee - cycles) / cycles.mean(), 95)
        if bpy.app.version >= (5, 0, 0):
            assert overflowed is (pool != "budget"), pool
    assert spread["budget"] < 0.12 < spread["16"], spread


def test_an_eevee_lamp_render_agrees_with_cycles_on_a_diffuse_scene(empty_file, bundled_probe, tmp_path):
    """The same 16 hard suns on a grey sphere and ground, direct light only (EEVEE has no bounce
    from the lamps), at 48 x 48: Cycles at 64 spp, EEVEE at 4 samples. Measured on forest.exr: the
    mean is 1.006 of Cycles' on 5.3 and 0.974 on 4.2; the median pixel differs by 0.9 % and 2.9 %, the
    95th percentile by 5.4 % and 6.7 % (shadow edges: EEVEE filters its shadow maps, and lowers their
    resolution for 16 suns)."""
    environment_world(empty_file, bundled_probe("forest.exr"))
    build_diffuse_scene(empty_file)
    bpy.ops.world.median_cut_lights(count=16)
    configure_cycles(empty_file, 64)
    empty_file.cycles.max_bounces = 0
    cycles = render_pixels(empty_file, str(tmp_path), "cycles").mean(axis=2)
    configure_eevee(empty_file, 4)
    eevee = render_pixels(empty_file, str(tmp_path), "eevee").mean(axis=2)
    assert eevee.shape == (RESOLUTION, RESOLUTION)
    assert eevee.mean() == pytest.approx(cycles.mean(), rel=0.04)
    relative = np.abs(eevee - cycles) / cycles.mean()
    assert np.median(relative) < 0.045 and np.percentile(relative, 95) < 0.1


def test_automatic_light_sampling_keeps_the_light_tree_for_light_from_below(empty_file, tmp_path):
    """A probe whose light is mostly under the horizon (as pbrt's Grace Cathedral in Blender's frame):
    without the tree, ground facing up would spend most of its light samples on suns it cannot see."""
    rgb = np.full((32, 64, 3), 0.1, np.float32)
    rgb[20:28] = 5.0  # bright below the horizon (rows from the top)
    environment_world(empty_file, write_exr(tmp_path / "below.exr", rgb))
    empty_file.cycles.use_light_tree = False
    assert bpy.ops.world.median_cut_lights(count=16) == {"FINISHED"}
    assert empty_file.cycles.use_light_tree
    assert bpy.ops.world.median_cut_lights_clear() == {"FINISHED"}
    assert not empty_file.cycles.use_light_tree
