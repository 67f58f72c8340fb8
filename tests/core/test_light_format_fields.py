"""Every field the USD and glTF writers store, read back field by field: with pxr's own API for
USD, by parsing the JSON text and the GLB container by hand for glTF. The expected values come from
the light-list document itself and from the two specifications, never from the writers."""

import json
import math
import os
import re
import struct

import numpy as np
import pytest
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux

from addon.core import usd_lights
from addon.core.gltf_lights import gltf_bytes, gltf_document, write_gltf
from addon.core.usd_lights import light_list_stage, write_usd

REC709 = np.array([0.2126, 0.7152, 0.0722])


def hand_made_document(count=12):
    """A light list of ``count`` hand-made lights (directions all round, one straight down, one
    straight up, one black light), with every top-level key light_list_document writes plus an
    irradiance_error. Width and height differ, so that a swapped or repeated size shows."""
    rng = np.random.default_rng(11)
    lights = []
    for index in range(count):
        direction = rng.normal(size=3)
        direction = [0.0, 0.0, -1.0] if index == 1 else [0.0, 0.0, 1.0] if index == 2 else list(
            direction / np.linalg.norm(direction))
        rgb = [0.0, 0.0, 0.0] if index == 3 else [float(c) for c in rng.uniform(0.01, 5.0, 3)]
        strength = float(REC709 @ rgb)
        lights.append({"direction": direction, "rgb": rgb, "strength": strength,
                       "color": [c / strength for c in rgb] if strength else [1.0, 1.0, 1.0],
                       "solid_angle": 0.05 * (index + 1), "angle": 0.01 * index, "spread_angle": 0.02 * index,
                       "sun_angle": 0.0 if index == 0 else 0.03 * index, "sun_strength": strength,
                       "region": [index, 2 * index, index + 5, 2 * index + 3],
                       "centroid_px": [index + 2.5, 2 * index + 1.25]})
    return {"format": "median-cut-lights", "version": 1,
            "source": {"path": "/probes/sky.exr", "width": 64, "height": 32, "sha256": "cd" * 32},
            "method": "variance_cut", "count": count, "strength_scale": 2.5,
            "rotation_euler_deg": [10.0, -20.0, 30.0], "horizon_split": False,
            "sun_angle_rule": {"rule": "region", "scale": 1.0},
            "total_rgb": [float(c) for c in np.sum(np.reshape([light["rgb"] for light in lights], (-1, 3)), axis=0)],
            "irradiance_error": {"rms": 0.01, "max": 0.05},
            "lights": lights}


def minimal_document():
    """The least light_list_stage reads: the lights and their total, nothing about the source."""
    light = hand_made_document(1)["lights"][0]
    return {"total_rgb": list(light["rgb"]), "lights": [light]}


# --- USD -------------------------------------------------------------------------------------

def custom_attributes(prim):
    """{name: (type name, value)} of every medianCutLights: attribute of ``prim``; each one must be custom."""
    found = {}
    for attribute in prim.GetAuthoredAttributes():
        name = attribute.GetName()
        if name.startswith("medianCutLights:"):
            assert attribute.IsCustom(), name
            found[name[len("medianCutLights:"):]] = (attribute.GetTypeName(), attribute.Get())
    return found


def as_tuple(value):
    return tuple(value) if isinstance(value, (Gf.Vec2i, Gf.Vec2d, Gf.Vec3d, Gf.Vec4i)) else value


def written_stage(tmp_path, document, name="lights.usda"):
    write_usd(tmp_path / name, document)
    return Usd.Stage.Open(str(tmp_path / name))


def test_usd_root_holds_every_document_field_under_its_name_and_type(tmp_path):
    document = hand_made_document()
    stage = written_stage(tmp_path, document)  # held: its prims die with it
    root = stage.GetDefaultPrim()
    assert root.GetPath() == Sdf.Path("/MedianCutLights") and root.IsA(UsdGeom.Xform)
    names = Sdf.ValueTypeNames
    expected = {
        "sourcePath": (names.String, "/probes/sky.exr"),
        "sourceSha256": (names.String, "cd" * 32),
        "sourceSize": (names.Int2, (64, 32)),  # (width, height)
        "method": (names.String, "variance_cut"),
        "strengthScale": (names.Double, 2.5),
        "rotationEulerDeg": (names.Double3, (10.0, -20.0, 30.0)),
        "totalRgb": (names.Double3, tuple(document["total_rgb"])),
        "irradianceError:rms": (names.Double, 0.01),
        "irradianceError:max": (names.Double, 0.05),
    }
    found = {name: (type_name, as_tuple(value)) for name, (type_name, value) in custom_attributes(root).items()}
    assert found == expected
    assert [attribute.GetName() for attribute in root.GetAuthoredAttributes()
            if not attribute.GetName().startswith("medianCutLights:")] == []


def test_usd_document_without_source_fields_gets_empty_and_identity_values(tmp_path):
    """A light list with only its lights (read_light_list asks for no more): empty strings, a 0 x 0
    source, strength scale 1, no rotation and no irradiance error."""
    document = minimal_document()
    stage = written_stage(tmp_path, document)  # held: its prims die with it
    root = stage.GetDefaultPrim()
    names = Sdf.ValueTypeNames
    found = {name: (type_name, as_tuple(value)) for name, (type_name, value) in custom_attributes(root).items()}
    assert found == {
        "sourcePath": (names.String, ""),
        "sourceSha256": (names.String, ""),
        "sourceSize": (names.Int2, (0, 0)),
        "method": (names.String, ""),
        "strengthScale": (names.Double, 1.0),
        "rotationEulerDeg": (names.Double3, (0.0, 0.0, 0.0)),
        "totalRgb": (names.Double3, tuple(document["total_rgb"])),
    }


def test_usd_light_prims_hold_every_light_field(tmp_path):
    """Each light, read back with pxr: its own attributes and nothing else, the UsdLux inputs
    (intensity Y(rgb) x (1 + cos(angle / 2)) / 2, colour rgb / Y(rgb), white for a black light;
    normalize on; angle in degrees), one orient op taking +Z to the direction, and the light-list
    fields kept verbatim as custom attributes of the right types."""
    document = hand_made_document()
    stage = written_stage(tmp_path, document)
    names = Sdf.ValueTypeNames
    children = stage.GetDefaultPrim().GetChildren()
    assert [child.GetName() for child in children] == [f"light_{index:02d}" for index in range(12)]
    for prim, light in zip(children, document["lights"]):
        assert prim.IsA(UsdLux.DistantLight)
        assert sorted(attribute.GetName() for attribute in prim.GetAuthoredAttributes()) == sorted([
            "inputs:angle", "inputs:color", "inputs:intensity", "inputs:normalize", "xformOp:orient", "xformOpOrder",
            "medianCutLights:rgb", "medianCutLights:direction", "medianCutLights:solidAngle",
            "medianCutLights:region", "medianCutLights:centroidPx"])
        found = {name: (type_name, as_tuple(value)) for name, (type_name, value) in custom_attributes(prim).items()}
        assert found == {
            "rgb": (names.Double3, tuple(light["rgb"])),
            "direction": (names.Double3, tuple(light["direction"])),
            "solidAngle": (names.Double, light["solid_angle"]),
            "region": (names.Int4, tuple(light["region"])),
            "centroidPx": (names.Double2, tuple(light["centroid_px"])),
        }
        luminance = float(REC709 @ light["rgb"])
        mean_cosine = (1.0 + math.cos(light["sun_angle"] / 2.0)) / 2.0
        assert math.isclose(prim.GetAttribute("inputs:intensity").Get(), luminance * mean_cosine, rel_tol=1e-6)
        color = np.array(prim.GetAttribute("inputs:color").Get())
        np.testing.assert_allclose(color, np.array(light["rgb"]) / luminance if luminance else 1.0, rtol=1e-6)
        assert prim.GetAttribute("inputs:normalize").Get() is True
        assert math.isclose(prim.GetAttribute("inputs:angle").Get(), math.degrees(light["sun_angle"]), rel_tol=1e-6)
        [op] = UsdGeom.Xformable(prim).GetOrderedXformOps()
        assert op.GetOpType() == UsdGeom.XformOp.TypeOrient and op.GetPrecision() == UsdGeom.XformOp.PrecisionDouble
        quaternion = op.Get()
        assert math.isclose(quaternion.GetLength(), 1.0, rel_tol=1e-12)
        np.testing.assert_allclose(Gf.Rotation(quaternion).TransformDir(Gf.Vec3d(0, 0, 1)), light["direction"],
                                   atol=1e-12)


def test_usd_in_memory_stage_is_z_up_metres_with_the_root_as_default_prim():
    stage = light_list_stage(minimal_document())
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z and UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert stage.GetDefaultPrim().GetPath() == Sdf.Path("/MedianCutLights")
    assert [prim.GetPath() for prim in stage.Traverse()] == [Sdf.Path("/MedianCutLights"),
                                                             Sdf.Path("/MedianCutLights/light_0")]


def test_usd_export_error_is_one_line_naming_the_file_and_pxrs_reason(tmp_path):
    """write_usd itself (light_formats refuses the name first) hands pxr a .usdz temporary, which
    pxr refuses to export to: the OSError names the file and the last line of pxr's error, and
    nothing is left behind."""
    path = tmp_path / "lights.usdz"
    with pytest.raises(OSError) as raised:
        write_usd(path, hand_made_document(2))
    message = str(raised.value)
    match = re.fullmatch(rf"{re.escape(str(path))}: USD could not write it \((.+)\)", message)
    assert match, message
    assert "usdz" in match.group(1) and not match.group(1).startswith("None")
    assert os.listdir(tmp_path) == []


def test_usd_export_that_returns_false_is_an_oserror_naming_the_file(monkeypatch, tmp_path):
    class Layer:
        def Export(self, path):
            return False

    class Stage:
        def GetRootLayer(self):
            return Layer()

    monkeypatch.setattr(usd_lights, "light_list_stage", lambda document: Stage())
    path = tmp_path / "lights.usda"
    with pytest.raises(OSError) as raised:
        write_usd(path, hand_made_document(1))
    assert str(raised.value) == f"{path}: USD could not write it"
    assert os.listdir(tmp_path) == []


# --- glTF ------------------------------------------------------------------------------------

def lights_reached_from_the_scene(gltf):
    """Indices of the KHR lights of every node reached from the default scene, depth first."""
    reached = []

    def visit(index):
        node = gltf["nodes"][index]
        if "extensions" in node:
            reached.append(node["extensions"]["KHR_lights_punctual"]["light"])
        for child in node.get("children", ()):
            visit(child)

    for index in gltf["scenes"][gltf["scene"]]["nodes"]:
        visit(index)
    return reached


@pytest.mark.parametrize("count, digits", [(12, 2), (1, 1), (0, 1)])
def test_gltf_names_scene_graph_and_asset(count, digits):
    """glTF 2.0: asset.version "2.0" and our generator; scene 0 with one root node named
    MedianCutLights whose children are every light node, in order; light i and its node both named
    "Median Cut Light i", zero-padded to the widest index; the document's other keys on the scene."""
    document = hand_made_document(count)
    gltf = json.loads(gltf_bytes(document))
    assert gltf["asset"] == {"version": "2.0", "generator": "Median Cut Lights"}
    assert gltf["scene"] == 0 and len(gltf["scenes"]) == 1
    scene = gltf["scenes"][0]
    assert set(scene) == {"name", "nodes", "extras"} and scene["name"] == "MedianCutLights" and scene["nodes"] == [0]
    assert gltf["nodes"][0] == {"name": "MedianCutLights", "children": list(range(1, count + 1))}
    assert len(gltf["nodes"]) == count + 1
    assert lights_reached_from_the_scene(gltf) == list(range(count))
    lights = gltf["extensions"]["KHR_lights_punctual"]["lights"]
    assert len(lights) == count
    for index, (light, node) in enumerate(zip(lights, gltf["nodes"][1:])):
        name = "Median Cut Light " + str(index).rjust(digits, "0")
        assert set(light) == {"name", "type", "intensity", "color", "extras"} and light["name"] == name
        assert set(node) == {"name", "rotation", "extensions"} and node["name"] == name
        assert light["extras"] == document["lights"][index]
    extras = scene["extras"]
    assert set(extras) == set(document) - {"lights"}
    assert all(extras[key] == document[key] for key in extras)


def test_gltf_text_is_json_indented_one_space_ending_in_a_newline():
    data = gltf_bytes(hand_made_document(2))
    text = data.decode("utf-8")
    assert text.endswith("}\n")
    assert text == json.dumps(json.loads(text), indent=1) + "\n"


def test_glb_header_chunk_and_padding_by_hand():
    """GLB: magic "glTF", version 2, the total length; one JSON chunk, its length a multiple of 4,
    the compact JSON (no newline, no indentation) padded with spaces (0x20) only."""
    for count in range(6):  # lengths that leave each remainder mod 4
        document = hand_made_document(count)
        data = gltf_bytes(document, binary=True)
        magic, version, length, chunk_length, chunk_type = struct.unpack_from("<4sIII4s", data)
        assert (magic, version, length, chunk_type) == (b"glTF", 2, len(data), b"JSON")
        assert chunk_length == len(data) - 20 and chunk_length % 4 == 0
        chunk = data[20:]
        body = chunk.rstrip(b" ")
        assert len(chunk) - len(body) < 4 and body.endswith(b"}")
        assert b"\n" not in chunk and body == json.dumps(json.loads(body)).encode()
        assert json.loads(body) == json.loads(gltf_bytes(document))


@pytest.mark.parametrize("binary", [False, True])
def test_gltf_refuses_nan_and_infinity(binary):
    """Not JSON: a NaN anywhere (here an irradiance error) is a ValueError, not a file no reader takes."""
    for bad in (math.nan, math.inf):
        document = hand_made_document(1)
        document["irradiance_error"]["rms"] = bad
        with pytest.raises(ValueError):
            gltf_bytes(document, binary=binary)


@pytest.mark.parametrize("name, binary", [("a.glb", True), ("b.GLB", True), ("c.gltf", False), ("d.json", False),
                                          ("e.glb.gltf", False)])
def test_write_gltf_picks_glb_by_the_name(tmp_path, name, binary):
    document = hand_made_document(2)
    write_gltf(tmp_path / name, document)
    data = (tmp_path / name).read_bytes()
    assert data.startswith(b"glTF") == binary
    body = data[20:] if binary else data
    assert json.loads(body) == gltf_document(document) == json.loads(gltf_bytes(document))
