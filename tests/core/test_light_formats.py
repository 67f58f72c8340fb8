"""USD and glTF light lists, read back with pxr and checked by USD's and Khronos's own validators."""

import json
import os
import struct
import sys

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom, UsdValidation

from addon.core.extract import extract_lights
from addon.core.gltf_lights import gltf_bytes
from addon.core.light_formats import chosen_format, format_of_suffix, with_format_suffix, write_light_list
from addon.core.light_list import light_list_document
from addon.core.probe import ProbeError, prepare_radiance
from addon.core.usd_lights import write_usd
from tests.light_list_checks import gltf_validator_reports, issue_codes, usd_lights


@pytest.fixture(scope="module")
def document():
    """A light list of a small probe with a saturated sun (colour channels above 1 after luminance
    normalisation), rotated, plus two hand-made lights: a black one and one straight below."""
    pixels = np.random.default_rng(5).random((32, 64, 3), dtype=np.float32)
    pixels[6, 20] = (900.0, 300.0, 40.0)
    light_set = extract_lights(prepare_radiance(pixels), 13, rotation_euler_deg=(10, 20, 30), strength_scale=2.0)
    document = light_list_document(light_set, "/probes/sky.exr", "ab" * 32,
                                   extra={"irradiance_error": {"rms": 0.01, "max": 0.05}})
    extra = [{"direction": [0.0, 0.0, -1.0], "rgb": [0.0, 0.0, 0.0], "strength": 0.0, "color": [1.0, 1.0, 1.0],
              "solid_angle": 0.0, "angle": 0.0, "sun_angle": 0.0, "region": [0, 31, 1, 32], "centroid_px": [0.5, 31.5]},
             {"direction": [0.0, 0.0, 1.0], "rgb": [0.5, 0.25, 0.0], "strength": 0.28505,
              "color": [1.754, 0.877, 0.0], "solid_angle": 0.1, "angle": 0.357, "sun_angle": 0.2, "region": [0, 0, 1, 1],
              "centroid_px": [0.5, 0.5]}]
    document["lights"] += extra
    document["count"] += len(extra)
    document["total_rgb"] = list(np.sum([light["rgb"] for light in document["lights"]], axis=0))
    return document


@pytest.mark.parametrize("name", ["lights.usda", "lights.usdc", "lights.usd"])
def test_usd_irradiance_angles_and_orientation_read_back_with_pxr(tmp_path, document, name):
    path = tmp_path / name
    write_usd(path, document)
    assert os.listdir(tmp_path) == [name]
    stage, lights = usd_lights(path)
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/MedianCutLights")
    parents = [prim.GetParent().GetPath() for prim, *_ in lights]
    assert parents == [Sdf.Path("/MedianCutLights")] * document["count"]
    for (prim, intensity, color, angle, direction), light in zip(lights, document["lights"]):
        # normalized: intensity x color is the irradiance at normal incidence, the cone's mean cosine of rgb
        mean_cosine = (1.0 + np.cos(light["sun_angle"] / 2.0)) / 2.0
        np.testing.assert_allclose(intensity * color, mean_cosine * np.asarray(light["rgb"]), rtol=1e-6, atol=1e-12)
        assert np.isclose(angle, np.degrees(light["sun_angle"]), rtol=1e-6)
        assert prim.GetAttribute("inputs:normalize").Get() is True
        np.testing.assert_allclose(direction, light["direction"], atol=1e-6)
        assert prim.GetAttribute("medianCutLights:solidAngle").Get() == light["solid_angle"]
        assert list(prim.GetAttribute("medianCutLights:region").Get()) == light["region"]
        assert prim.GetAttribute("medianCutLights:rgb").IsCustom()
    root = stage.GetDefaultPrim()
    assert root.GetAttribute("medianCutLights:sourceSha256").Get() == "ab" * 32
    assert root.GetAttribute("medianCutLights:sourcePath").Get() == "/probes/sky.exr"
    assert root.GetAttribute("medianCutLights:irradianceError:rms").Get() == 0.01
    assert (path.read_bytes()[:8] == b"PXR-USDC") == (name in ("lights.usdc", "lights.usd"))


def validation_errors(stage):
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) >= 20
    return [(error.GetName(), error.GetMessage()) for error in UsdValidation.ValidationContext(validators).Validate(stage)]


@pytest.mark.parametrize("name", ["lights.usda", "lights.usdc"])
def test_usd_passes_every_registered_validator(tmp_path, document, name):
    write_usd(tmp_path / name, document)
    assert validation_errors(Usd.Stage.Open(str(tmp_path / name))) == []


def test_usd_validation_does_catch_a_stage_without_units(tmp_path, document):
    """The check above can fail: the same lights without upAxis and metersPerUnit are flagged."""
    write_usd(tmp_path / "lights.usda", document)
    stage = Usd.Stage.Open(str(tmp_path / "lights.usda"))
    assert stage.ClearMetadata("upAxis") and stage.ClearMetadata("metersPerUnit")
    errors = validation_errors(stage)
    assert any("upAxis" in message or "metersPerUnit" in message for _, message in errors), errors


def gltf_lights_in_blender_axes(gltf):
    """(lux, color, direction the light comes from in Blender's Z-up axes) of every glTF light node."""
    lights = gltf["extensions"]["KHR_lights_punctual"]["lights"]
    found = []
    for node in gltf["nodes"]:
        if "extensions" not in node:
            continue
        light = lights[node["extensions"]["KHR_lights_punctual"]["light"]]
        x, y, z, w = node["rotation"]
        matrix = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                           [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                           [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        gx, gy, gz = -(matrix @ (0.0, 0.0, -1.0))  # glTF lights shine along the node's -Z
        found.append((light["intensity"], np.array(light["color"]), np.array([gx, -gz, gy]), light))
    return found


def test_gltf_lights_carry_our_irradiance_direction_and_extras(document):
    gltf = json.loads(gltf_bytes(document))
    assert gltf["asset"]["version"] == "2.0" and gltf["extensionsUsed"] == ["KHR_lights_punctual"]
    lights = gltf_lights_in_blender_axes(gltf)
    assert len(lights) == document["count"]
    for (lux, color, direction, light), ours in zip(lights, document["lights"]):
        assert light["type"] == "directional" and np.all((0 <= color) & (color <= 1))
        np.testing.assert_allclose(lux / 683 * color, ours["rgb"], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(direction, ours["direction"], atol=1e-12)
        assert light["extras"] == ours
    assert gltf["scenes"][0]["extras"]["source"]["sha256"] == "ab" * 32
    assert gltf["scenes"][0]["extras"]["total_rgb"] == document["total_rgb"]


def test_glb_is_the_same_json_in_the_binary_container(document):
    data = gltf_bytes(document, binary=True)
    magic, version, length = struct.unpack_from("<4sII", data)
    chunk_length, chunk_type = struct.unpack_from("<I4s", data, 12)
    assert (magic, version, length, chunk_type) == (b"glTF", 2, len(data), b"JSON")
    assert chunk_length % 4 == 0 and 20 + chunk_length == len(data)
    assert json.loads(data[20:]) == json.loads(gltf_bytes(document))


def test_khronos_validator_finds_nothing_in_gltf_or_glb(tmp_path, document):
    for name in ("lights.gltf", "lights.glb"):
        write_light_list(tmp_path / name, document)
    for report in gltf_validator_reports(tmp_path / "lights.gltf", tmp_path / "lights.glb"):
        issues = report["issues"]
        assert (issues["numErrors"], issues["numWarnings"], issues["numInfos"]) == (0, 0, 0), issue_codes(report)
        assert report["info"]["extensionsUsed"] == ["KHR_lights_punctual"]


def test_fitted_lights_pass_every_usd_validator_and_the_khronos_validator(tmp_path):
    """The fit's lights (unequal energies, bounding-rectangle regions) in USD and glTF, as the cut's are."""
    pixels = np.random.default_rng(8).random((32, 64, 3), dtype=np.float32)
    pixels[9, 41] = (700.0, 500.0, 90.0)
    light_set = extract_lights(prepare_radiance(pixels), 8, method="fit", rotation_euler_deg=(0, 0, 75))
    document = light_list_document(light_set, "/probes/fit.exr", "cd" * 32)
    write_usd(tmp_path / "fit.usda", document)
    assert validation_errors(Usd.Stage.Open(str(tmp_path / "fit.usda"))) == []
    _, lights = usd_lights(tmp_path / "fit.usda")
    for (_, intensity, color, _, direction), light in zip(lights, document["lights"]):
        mean_cosine = (1.0 + np.cos(light["sun_angle"] / 2.0)) / 2.0
        np.testing.assert_allclose(intensity * color, mean_cosine * np.asarray(light["rgb"]), rtol=1e-6)
        np.testing.assert_allclose(direction, light["direction"], atol=1e-6)
    for name in ("fit.gltf", "fit.glb"):
        write_light_list(tmp_path / name, document)
    for report in gltf_validator_reports(tmp_path / "fit.gltf", tmp_path / "fit.glb"):
        issues = report["issues"]
        assert (issues["numErrors"], issues["numWarnings"], issues["numInfos"]) == (0, 0, 0), issue_codes(report)


def test_khronos_validator_checks_the_lights(tmp_path, document):
    """The check above can fail: a colour above 1 and a rotation that is not a unit are errors."""
    gltf = json.loads(gltf_bytes(document))
    gltf["extensions"]["KHR_lights_punctual"]["lights"][0]["color"] = [1.5, 1, 1]
    gltf["nodes"][1]["rotation"] = [0, 0, 0.5, 0.5]
    (tmp_path / "bad.gltf").write_text(json.dumps(gltf))
    [report] = gltf_validator_reports(tmp_path / "bad.gltf")
    assert set(issue_codes(report)) == {("VALUE_NOT_IN_RANGE", "/extensions/KHR_lights_punctual/lights/0/color/0"),
                                        ("ROTATION_NON_UNIT", "/nodes/1/rotation")}


@pytest.mark.parametrize("name, key, expected", [
    ("a/lights.json", None, "json"), ("lights.USDA", None, "usd"), ("lights.usdc", None, "usd"),
    ("lights.usd", None, "usd"), ("lights.gltf", None, "gltf"), ("lights.GLB", None, "gltf"),
    ("lights.txt", None, "json"), (os.devnull, None, "json"), ("lights.usdc", "usd", "usd"),
    ("lights.usda", "gltf", "gltf"), ("lights.json", "gltf", "gltf"), ("lights", "json", "json"),
])
def test_the_suffix_picks_the_format_unless_one_is_named(name, key, expected):
    assert chosen_format(name, key) == expected


def test_a_named_format_is_written_whatever_the_suffix(tmp_path, document):
    """glTF and JSON readers go by the contents (Blender's glTF importer and the Khronos validator
    read a glTF named .dat or .json); USD is the exception, below."""
    write_light_list(tmp_path / "a.dat", document, "gltf")
    write_light_list(tmp_path / "c.usda", document, "json")
    assert json.loads((tmp_path / "a.dat").read_text())["asset"]["version"] == "2.0"
    assert json.loads((tmp_path / "c.usda").read_text())["format"] == "median-cut-lights"


@pytest.mark.parametrize("name", ["lights.json", "lights.dat", "lights", "lights.gltf", "lights.usda.txt"])
def test_usd_under_a_name_usd_does_not_open_is_refused_in_one_line(tmp_path, document, name):
    path = tmp_path / name
    with pytest.raises(ProbeError) as error:
        write_light_list(path, document, "usd")
    assert str(error.value) == (f"{path}: USD tools open a file by its suffix and would not open this one; "
                                "name the file .usda, .usdc or .usd")
    assert os.listdir(tmp_path) == []


def test_usd_text_under_another_name_does_not_open_in_pxr(tmp_path, document):
    """Why the name is refused: the same .usda text that opens under .usda does not under .dat."""
    write_usd(tmp_path / "lights.usda", document)
    (tmp_path / "lights.dat").write_bytes((tmp_path / "lights.usda").read_bytes())
    assert Usd.Stage.Open(str(tmp_path / "lights.usda"))
    with pytest.raises(Exception, match="lights.dat"):
        Usd.Stage.Open(str(tmp_path / "lights.dat"))


def test_unknown_and_unavailable_formats_are_refused_in_one_line(monkeypatch, tmp_path, document):
    with pytest.raises(ProbeError) as error:
        chosen_format("lights.fbx", "fbx")
    assert str(error.value) == "unknown light-list format 'fbx' (choose from json, usd, gltf)"
    monkeypatch.setitem(sys.modules, "pxr.UsdLux", None)  # as if pxr were not installed
    with pytest.raises(ProbeError, match=r"lights.usda: writing USD needs the pxr module .*pip install usd-core"):
        write_light_list(tmp_path / "lights.usda", document)
    assert os.listdir(tmp_path) == []
    assert chosen_format("lights.gltf") == "gltf"


@pytest.mark.parametrize("key", [None, "usd", "json"])
def test_a_usdz_name_is_refused_whatever_the_format(tmp_path, document, key):
    """A .usdz is a zip package: neither usda text nor JSON under that name would open in a USD tool."""
    path = tmp_path / "lights.USDZ"
    with pytest.raises(ProbeError) as error:
        write_light_list(path, document, key)
    assert str(error.value) == f"{path}: USDZ packages are not written; name the file .usda, .usdc or .usd"
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("path, key, expected", [
    ("lights.json", "usd", "lights.usda"), ("lights.usdc", "usd", "lights.usdc"), ("lights", "gltf", "lights.gltf"),
    ("lights.glb", "json", "lights.json"), ("lights.v2", "usd", "lights.v2.usda"), ("dir/x.GLB", "gltf", "dir/x.GLB"),
])
def test_with_format_suffix(path, key, expected):
    assert with_format_suffix(path, key) == expected
    assert format_of_suffix(expected) == key
