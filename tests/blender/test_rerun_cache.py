"""Create Lights reruns on an unchanged world reuse what the last run read (blender/world_cache.py),
give the very bytes of a run that reads the world afresh, and never the lamps of an older world."""

import os

import bpy
import numpy as np
import OpenEXR
import pytest

from addon.blender import world_cache
from addon.blender.lamps import constellation_document
from addon.core.sphere import pixel_direction
from tests.exr_files import write_exr

from .worlds import environment_world, generated_image

WIDTH, HEIGHT = 64, 32
SPOTS = {"east": (12, 9), "west": (45, 20)}  # (x, y) of a probe's one bright pixel


def spot_probe(spot):
    """A dim sky with one pixel 10^5 times brighter at SPOTS[spot]."""
    rgb = np.full((HEIGHT, WIDTH, 3), 0.01, np.float32)
    x, y = SPOTS[spot]
    rgb[y, x] = (1000.0, 900.0, 800.0)
    return rgb


def write_spot_probe(path, spot):
    """An uncompressed EXR: both probes give files of the same size."""
    return write_exr(path, spot_probe(spot), compression=OpenEXR.NO_COMPRESSION)


@pytest.fixture
def counted_reads(monkeypatch):
    """The number of world images read so far, by any reader."""
    reads = []
    read = world_cache.read_world_image
    monkeypatch.setattr(world_cache, "read_world_image", lambda image: reads.append(image.name) or read(image))
    return reads


def light_list_bytes(tmp_path, **options):
    """Create Lights with ``options``, then the exported light-list JSON's bytes."""
    assert bpy.ops.world.median_cut_lights(**options) == {"FINISHED"}
    target = tmp_path / "lights.json"
    assert bpy.ops.world.median_cut_lights_export(filepath=str(target)) == {"FINISHED"}
    return target.read_bytes()


def uncached_bytes(tmp_path, **options):
    world_cache.release_kept_world()
    return light_list_bytes(tmp_path, **options)


def brightest_direction(scene):
    document = constellation_document(scene)
    return max(document["lights"], key=lambda light: light["strength"])["direction"]


def points_at(direction, spot):
    x, y = SPOTS[spot]
    return np.allclose(direction, pixel_direction(x + 0.5, y + 0.5, WIDTH, HEIGHT), atol=0.02)


RERUNS = [dict(count=16), dict(count=32, method="variance"), dict(count=8, shadow_softness="spread"),
          dict(count=16, horizon_split=True, shadow_softness="region"),
          dict(count=4, method="variance", horizon_split=True),
          dict(count=4, method="variance", horizon_split=True, shadow_softness="spread", angle_scale=0.5,
               hide_world_lighting=False)]  # the last run's lights, other shadows and world lighting


def test_reruns_read_the_world_once_and_give_the_bytes_of_a_fresh_read(empty_file, tmp_path, counted_reads):
    environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"), strength=2.0)
    light_list_bytes(tmp_path, count=64)
    assert counted_reads == ["sky.exr"] and world_cache.kept_megabytes() > 0.0
    for options in RERUNS:
        cached = light_list_bytes(tmp_path, **options)
        assert counted_reads == ["sky.exr"], options  # nothing read again
        assert cached == uncached_bytes(tmp_path, **options), options
        assert len(counted_reads) == 2  # the fresh read, kept in turn for the next rerun
        counted_reads.clear()
        counted_reads.append("sky.exr")


def test_the_world_image_is_never_decoded_by_blender_on_the_openexr_path(empty_file, tmp_path):
    """The rig's record of the image used to ask for image.size, which loads the whole image into Blender."""
    _, texture, _ = environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    light_list_bytes(tmp_path, count=8)
    assert not texture.image.has_data


@pytest.mark.parametrize("replace", ["renamed over", "written in place"])
def test_a_file_replaced_by_one_of_the_same_size_and_time_gives_its_own_lamps(empty_file, tmp_path, replace):
    path = write_spot_probe(tmp_path / "sky.exr", "east")
    environment_world(empty_file, path)
    before = light_list_bytes(tmp_path, count=8)
    assert points_at(brightest_direction(empty_file), "east")
    stat = os.stat(path)
    other = write_spot_probe(tmp_path / "other.exr", "west")
    if replace == "renamed over":
        os.replace(other, path)
    else:
        with open(path, "r+b") as handle:
            handle.write(open(other, "rb").read())
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # the old modification time
    assert (os.stat(path).st_size, os.stat(path).st_mtime_ns) == (stat.st_size, stat.st_mtime_ns)
    after = light_list_bytes(tmp_path, count=8)
    assert points_at(brightest_direction(empty_file), "west")
    assert after != before and after == uncached_bytes(tmp_path, count=8)


def test_pixels_blender_held_before_the_file_changed_are_not_kept_past_a_reload(empty_file, tmp_path):
    """Blender renders the pixels it holds, not the file: lamps follow them, and a reload, which a kept
    world could not tell apart, brings the file's."""
    path = write_spot_probe(tmp_path / "sky.exr", "east")
    _, texture, _ = environment_world(empty_file, path)
    light_list_bytes(tmp_path, count=8)
    image = texture.image
    image.pixels.foreach_get(np.empty(WIDTH * HEIGHT * 4, np.float32))  # Blender holds the east probe now
    stat = os.stat(path)
    os.replace(write_spot_probe(tmp_path / "other.exr", "west"), path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
    light_list_bytes(tmp_path, count=8)
    assert points_at(brightest_direction(empty_file), "east")  # what Blender still renders
    image.reload()
    image.pixels.foreach_get(np.empty(WIDTH * HEIGHT * 4, np.float32))  # the west probe, as a viewport loads it
    light_list_bytes(tmp_path, count=8)
    assert points_at(brightest_direction(empty_file), "west")


def test_edited_pixels_give_their_own_lamps_and_are_never_kept(empty_file, tmp_path, counted_reads):
    _, texture, _ = environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    before = light_list_bytes(tmp_path, count=8)
    rgba = np.concatenate([spot_probe("west"), np.ones((HEIGHT, WIDTH, 1), np.float32)], axis=2)[::-1]
    texture.image.pixels.foreach_set(np.ascontiguousarray(rgba).ravel())
    assert texture.image.is_dirty
    edited = light_list_bytes(tmp_path, count=8)
    assert points_at(brightest_direction(empty_file), "west")
    assert edited != before and edited == light_list_bytes(tmp_path, count=8)
    assert len(counted_reads) == 3 and world_cache.kept_megabytes() == 0.0


def test_another_colour_space_gives_its_own_lamps(empty_file, tmp_path):
    _, texture, _ = environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    linear = light_list_bytes(tmp_path, count=8)
    texture.image.colorspace_settings.name = "sRGB"  # Blender now decodes the float values as sRGB
    as_srgb = light_list_bytes(tmp_path, count=8)
    assert as_srgb != linear and as_srgb == uncached_bytes(tmp_path, count=8)


def test_a_new_strength_or_rotation_is_another_world(empty_file, tmp_path, counted_reads):
    _, texture, background = environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    light_list_bytes(tmp_path, count=8)
    background.inputs["Strength"].default_value = 3.0
    stronger = light_list_bytes(tmp_path, count=8)
    texture.texture_mapping.rotation[2] = 0.5
    turned = light_list_bytes(tmp_path, count=8)
    assert len(counted_reads) == 3
    assert turned == uncached_bytes(tmp_path, count=8)
    texture.texture_mapping.rotation[2] = 0.0
    assert stronger == uncached_bytes(tmp_path, count=8)


def test_nothing_is_kept_when_memory_is_short(empty_file, tmp_path, counted_reads, monkeypatch):
    environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    light_list_bytes(tmp_path, count=8)
    assert world_cache.kept_megabytes() > 0.0
    monkeypatch.setattr(world_cache, "free_memory_bytes", lambda: 1000)
    light_list_bytes(tmp_path, count=8)
    light_list_bytes(tmp_path, count=8)
    assert len(counted_reads) == 3 and world_cache.kept_megabytes() == 0.0


def test_packed_and_generated_images(empty_file, tmp_path, counted_reads):
    _, texture, _ = environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    texture.image.pack()
    packed = light_list_bytes(tmp_path, count=8)
    assert packed == light_list_bytes(tmp_path, count=8) and len(counted_reads) == 1
    texture.image = generated_image("painted", spot_probe("west"))  # pixels set by a script: unsaved edits
    assert texture.image.is_dirty
    light_list_bytes(tmp_path, count=8)
    light_list_bytes(tmp_path, count=8)
    assert len(counted_reads) == 3 and points_at(brightest_direction(empty_file), "west")


def test_loading_another_file_forgets_the_kept_world(empty_file, tmp_path):
    environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    light_list_bytes(tmp_path, count=8)
    assert world_cache.kept_megabytes() > 0.0
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert world_cache.kept_megabytes() == 0.0


@pytest.mark.parametrize("probe", ["exr", "probulator/grace.hdr"])
def test_pixels_blender_already_holds_are_kept_where_the_file_gives_the_same(empty_file, tmp_path, counted_reads,
                                                                              shared_probe, probe):
    """A world shown in a viewport before the first run: its file, decoded once more, is what Blender
    holds, so the reruns reuse it."""
    path = write_spot_probe(tmp_path / "sky.exr", "east") if probe == "exr" else shared_probe(probe)
    _, texture, _ = environment_world(empty_file, path)
    width, height = texture.image.size  # Blender decodes the image, as a viewport showing it does
    texture.image.pixels.foreach_get(np.empty(width * height * 4, np.float32))
    first = light_list_bytes(tmp_path, count=16)
    assert light_list_bytes(tmp_path, count=16) == first and len(counted_reads) == 1
    assert first == uncached_bytes(tmp_path, count=16)


def test_another_grading_of_the_image_is_another_world(empty_file, tmp_path, counted_reads):
    world, texture, background = environment_world(empty_file, write_spot_probe(tmp_path / "sky.exr", "east"))
    gamma = world.node_tree.nodes.new("ShaderNodeGamma")
    world.node_tree.links.new(texture.outputs["Color"], gamma.inputs["Color"])
    world.node_tree.links.new(gamma.outputs["Color"], background.inputs["Color"])
    gamma.inputs["Gamma"].default_value = 2.2
    squared = light_list_bytes(tmp_path, count=8)
    gamma.inputs["Gamma"].default_value = 1.0
    unit = light_list_bytes(tmp_path, count=8)
    assert len(counted_reads) == 2 and unit != squared
    assert unit == uncached_bytes(tmp_path, count=8)
