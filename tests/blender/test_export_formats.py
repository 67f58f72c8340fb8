"""Export as USD and glTF from Blender, read back by Blender's own importers and by pxr; relative
paths, file modes, and a USD choice that says why it is unavailable."""

import json
import math
import os
import stat
import sys
from types import SimpleNamespace

import bpy
import numpy as np
import pytest
from mathutils import Vector

from addon.blender.operators.export_lights import WORLD_OT_median_cut_lights_export, format_items
from addon.core.light_list import read_light_list
from tests.light_list_checks import usd_lights

from .worlds import environment_world


@pytest.fixture
def constellation(empty_file, bundled_probe, tmp_path):
    """16 lamps of the forest HDRI with region-size suns, and their light list as the JSON export."""
    environment_world(empty_file, bundled_probe("forest.exr"))
    assert bpy.ops.world.median_cut_lights(count=16, shadow_softness="region") == {"FINISHED"}
    bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "lights.json"))
    return read_light_list(tmp_path / "lights.json")


def imported_suns():
    """(direction the light comes from, energy, colour, angle) of every sun, by name."""
    suns = sorted((obj for obj in bpy.data.objects if obj.type == "LIGHT" and obj.data.type == "SUN"),
                  key=lambda obj: obj.name)
    return [(np.array(-(obj.matrix_world.to_3x3() @ Vector((0, 0, -1))).normalized()), obj.data.energy,
             np.array(obj.data.color), obj.data.angle) for obj in suns]


@pytest.mark.parametrize("name", ["lights.gltf", "lights.glb"])
def test_blenders_gltf_importer_gives_back_our_directions_and_irradiance(constellation, tmp_path, name):
    assert bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / name)) == {"FINISHED"}
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert bpy.ops.import_scene.gltf(filepath=str(tmp_path / name)) == {"FINISHED"}
    suns = imported_suns()
    assert len(suns) == constellation["count"] == 16
    for (direction, energy, color, _), light in zip(suns, constellation["lights"]):
        np.testing.assert_allclose(direction, light["direction"], atol=1e-5)
        np.testing.assert_allclose(energy * color, light["rgb"], rtol=1e-5)
        assert np.isclose(energy, max(light["rgb"]), rtol=1e-5)  # glTF's colour has its largest channel at 1
        assert np.isclose(energy * (color @ (0.2126, 0.7152, 0.0722)), light["strength"], rtol=1e-5)
    assert bpy.context.scene["total_rgb"].to_list() == pytest.approx(constellation["total_rgb"], rel=1e-12)


def test_pxr_reads_our_operators_usd(constellation, tmp_path):
    assert bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "lights.usda")) == {"FINISHED"}
    _, lights = usd_lights(tmp_path / "lights.usda")
    # normalized distant lights: intensity is the irradiance at normal incidence, as a Blender sun's
    # Strength is, so the region-size cone's rgb comes with its mean cosine and equals the lamp's Strength
    for (_, intensity, color, _, _), light in zip(lights, constellation["lights"]):
        mean_cosine = (1.0 + math.cos(light["sun_angle"] / 2.0)) / 2.0
        np.testing.assert_allclose(intensity * color, mean_cosine * np.asarray(light["rgb"]), rtol=1e-6)
    assert sorted(intensity for _, intensity, *_ in lights) == pytest.approx(
        sorted(obj.data.energy for obj in bpy.data.objects if obj.type == "LIGHT"), rel=1e-6)
    np.testing.assert_allclose([angle for *_, angle, _ in lights],
                               [math.degrees(light["sun_angle"]) for light in constellation["lights"]], rtol=1e-6)


def test_blenders_usd_importer_makes_suns_four_times_brighter_and_twice_as_wide(constellation, tmp_path):
    """What users get when Blender imports our (correct) USD: it multiplies intensity by 4 and reads
    inputs:angle as half the sun's angle. Its exporter does the reverse, measured on our lamps."""
    suns = sorted((obj.data.energy, obj.data.angle) for obj in bpy.data.objects if obj.type == "LIGHT")
    bpy.ops.wm.usd_export(filepath=str(tmp_path / "by_blender.usda"))
    _, exported = usd_lights(tmp_path / "by_blender.usda")
    assert len(exported) == len(suns) == 16
    for (energy, sun_angle), (intensity, angle) in zip(suns, sorted((i, a) for _, i, _, a, _ in exported)):
        assert np.isclose(intensity, energy / 4, rtol=1e-6)
        assert np.isclose(angle, math.degrees(sun_angle) / 2, rtol=1e-5)

    assert bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "lights.usda")) == {"FINISHED"}
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    assert bpy.ops.wm.usd_import(filepath=str(tmp_path / "lights.usda")) == {"FINISHED"}
    suns = imported_suns()
    assert len(suns) == 16
    for (direction, energy, color, angle), light in zip(suns, constellation["lights"]):
        np.testing.assert_allclose(direction, light["direction"], atol=1e-5)
        assert np.isclose(energy / light["sun_strength"], 4.0, rtol=1e-6)
        np.testing.assert_allclose(color, light["color"], rtol=1e-6)
        assert np.isclose(angle / light["sun_angle"], 2.0, rtol=1e-6)


@pytest.mark.parametrize("name, fmt, starts", [("lights.dat", "GLTF", b'{\n "asset"'),
                                               ("lights.usdc", "USD", b"PXR-USDC"),
                                               ("lights.usda", "JSON", b'{\n "format"')])
def test_format_option_overrides_the_suffix(constellation, tmp_path, name, fmt, starts):
    assert bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / name), format=fmt) == {"FINISHED"}
    assert (tmp_path / name).read_bytes().startswith(starts)


def refusal(**export):
    """The one line the export operator refuses with."""
    with pytest.raises(RuntimeError) as refused:
        bpy.ops.world.median_cut_lights_export(**export)
    message = str(refused.value).strip()
    assert "\n" not in message and "Traceback" not in message, message
    return message.removeprefix("Error: ")


@pytest.mark.parametrize("name", ["lights.json", "lights", "lights.dat"])
def test_usd_under_a_name_usd_cannot_open_is_refused_in_one_line(constellation, tmp_path, name):
    before = sorted(os.listdir(tmp_path))
    assert refusal(filepath=str(tmp_path / name), format="USD") == (
        f"{tmp_path / name}: USD tools open a file by its suffix and would not open this one; "
        "name the file .usda, .usdc or .usd")
    assert sorted(os.listdir(tmp_path)) == before


def test_an_empty_path_says_no_file_name_was_given(constellation, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = sorted(os.listdir(tmp_path))
    assert refusal(filepath="") == "Export: no file name given; name the file to write"
    assert refusal(filepath=str(tmp_path) + os.sep) == f"{tmp_path}{os.sep}: is a folder, expected a file name"
    assert sorted(os.listdir(tmp_path)) == before


def test_a_constellation_whose_lamps_were_all_deleted_is_not_exported(constellation, tmp_path):
    for lamp in [obj for obj in bpy.context.scene.objects if obj.type == "LIGHT"]:
        bpy.data.objects.remove(lamp)
    before = sorted(os.listdir(tmp_path))
    assert refusal(filepath=str(tmp_path / "none.json")) == (
        "Every lamp of this scene's Median Cut Lights was deleted, so there is nothing to export: click Update "
        "Lights (or Create Lights) to make them again")
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("strength, read", [(3e38, "(inf, inf, inf)"), (1e-41, "(")])  # (a few digits)
def test_lamps_a_float32_cannot_hold_are_never_made(empty_file, bundled_probe, strength, read):
    """A sun's Strength is single precision: a Background strength of 3e38 would make lamps of
    Strength inf, one of 1e-41 lamps of a few digits (float32's subnormals). Create Lights refuses
    in one line, and the scene is as it was; strength 1e30 is still held."""
    _, _, background = environment_world(empty_file, bundled_probe("forest.exr"), strength=strength)
    assert background.inputs["Strength"].default_value == pytest.approx(strength, rel=1e-3)
    with pytest.raises(RuntimeError) as refused:
        bpy.ops.world.median_cut_lights(count=4)
    message = str(refused.value).strip().removeprefix("Error: ")
    assert "\n" not in message and message.startswith("Blender's sun lamps cannot hold light 0's irradiance rgb ")
    assert f"it would read back as {read}" in message and message.endswith("; use a world strength nearer 1")
    assert [obj.type for obj in bpy.data.objects] == [] and len(bpy.data.lights) == 0
    assert [collection.name for collection in bpy.data.collections] == []
    background.inputs["Strength"].default_value = 1e30
    assert bpy.ops.world.median_cut_lights(count=4) == {"FINISHED"}
    assert all(np.isfinite(lamp.energy) and lamp.energy > 1e29 for lamp in bpy.data.lights)


def test_relative_path_is_next_to_the_saved_blend_file(constellation, tmp_path):
    (tmp_path / "project").mkdir()
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "project" / "scene.blend"))
    assert bpy.ops.world.median_cut_lights_export(filepath="//lights.json") == {"FINISHED"}
    assert bpy.ops.world.median_cut_lights_export(filepath="//lights.glb") == {"FINISHED"}
    assert sorted(os.listdir(tmp_path / "project")) == ["lights.glb", "lights.json", "scene.blend"]
    assert read_light_list(tmp_path / "project" / "lights.json")["count"] == 16


def test_relative_path_in_an_unsaved_file_is_refused_in_one_line(constellation, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = {path: os.path.exists(path) and os.stat(path).st_mtime for path in ("/lights.json", "lights.json")}
    with pytest.raises(RuntimeError) as refused:
        bpy.ops.world.median_cut_lights_export(filepath="//lights.json")
    message = str(refused.value).strip()
    assert "\n" not in message and "//lights.json is relative to the .blend file, which is not saved yet" in message
    assert {path: os.path.exists(path) and os.stat(path).st_mtime for path in before} == before


def test_export_modes_follow_the_umask_and_the_replaced_file(constellation, tmp_path):
    previous = os.umask(0o022)
    try:
        for name in ("new.json", "new.usda", "new.gltf"):
            bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / name))
            assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == 0o644
        (tmp_path / "private.glb").write_bytes(b"")
        os.chmod(tmp_path / "private.glb", 0o600)
        bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "private.glb"))
        assert stat.S_IMODE(os.stat(tmp_path / "private.glb").st_mode) == 0o600
        assert (tmp_path / "private.glb").read_bytes().startswith(b"glTF")
    finally:
        os.umask(previous)


def test_usd_without_pxr_is_shown_unavailable_and_refused(constellation, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "pxr.UsdLux", None)  # as if this Blender had no pxr
    descriptions = {identifier: description for identifier, _, description, _ in format_items(None, None)}
    assert descriptions["USD"].startswith("Unavailable: writing USD needs the pxr module")
    assert not descriptions["GLTF"].startswith("Unavailable")
    for arguments in ({"filepath": str(tmp_path / "lights.usda")},
                      {"filepath": str(tmp_path / "x.usdc"), "format": "USD"}):
        with pytest.raises(RuntimeError, match="writing USD needs the pxr module"):
            bpy.ops.world.median_cut_lights_export(**arguments)
    assert sorted(os.listdir(tmp_path)) == ["lights.json"]
    assert bpy.ops.world.median_cut_lights_export(filepath=str(tmp_path / "lights.gltf")) == {"FINISHED"}


@pytest.mark.parametrize("path, fmt, expected_path", [
    ("/a/lights.json", "USD", "/a/lights.usda"), ("/a/lights.glb", "JSON", "/a/lights.json"),
    ("/a/lights", "GLTF", "/a/lights.gltf"), ("/a/lights.usdc", "USD", "/a/lights.usdc"),
])
def test_file_browser_check_gives_the_name_the_formats_suffix(path, fmt, expected_path):
    operator = SimpleNamespace(filepath=path, format=fmt)
    changed = WORLD_OT_median_cut_lights_export.check(operator, None)
    assert (operator.filepath, changed) == (expected_path, path != expected_path)

