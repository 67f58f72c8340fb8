"""The light-list JSON (docs/light-list-format.md): its fields, atomic writing and the reader's checks."""

import json
import os
from dataclasses import replace

import pytest

from addon.core.light_list import (
    light_list_document, light_set_from_document, read_earlier_json, read_light_list, write_bytes_atomically,
    write_json_atomically)
from addon.core.lights import Light, LightSet

LIGHT = Light(direction=(0.0, 0.6, 0.8), rgb=(1.0, 2.0, 3.0), strength=1.8682, color=(0.5, 1.0, 1.5),
              solid_angle=0.25, angle=0.56, region=(0, 1, 4, 3), centroid_px=(2.5, 1.75), spread_angle=0.3)
LIGHT_SET = LightSet(lights=[LIGHT, LIGHT], width=8, height=4, method="variance", strength_scale=2.0,
                     rotation_euler_deg=(10.0, 20.0, 30.0))


def test_the_document_has_every_documented_key():
    document = light_list_document(LIGHT_SET, "/probes/sky.exr", "ab" * 32, extra={"irradiance_error": {"rms": 0.1}})
    light = {"direction": [0.0, 0.6, 0.8], "rgb": [1.0, 2.0, 3.0], "strength": 1.8682, "color": [0.5, 1.0, 1.5],
             "solid_angle": 0.25, "angle": 0.56, "spread_angle": 0.3, "sun_angle": 0.56, "region": [0, 1, 4, 3],
             "centroid_px": [2.5, 1.75]}
    for entry in document["lights"]:  # a region-size sun of 0.56 rad: its cone's mean cosine (1 + cos 0.28) / 2
        assert entry.pop("sun_strength") == pytest.approx(1.8682 * 0.98052772, rel=1e-8)
    assert document == {
        "format": "median-cut-lights", "version": 1,
        "source": {"path": "/probes/sky.exr", "width": 8, "height": 4, "sha256": "ab" * 32},
        "method": "variance", "count": 2, "strength_scale": 2.0, "rotation_euler_deg": [10.0, 20.0, 30.0],
        "horizon_split": False, "sun_angle_rule": {"rule": "region", "scale": 1.0},
        "total_rgb": [2.0, 4.0, 6.0], "lights": [light, light], "irradiance_error": {"rms": 0.1}}
    assert json.loads(json.dumps(document)) == document
    assert "irradiance_error" not in light_list_document(LIGHT_SET, "p", "s")
    spread = light_list_document(LIGHT_SET, "p", "s", sun_angle_rule="spread", sun_angle_scale=2.0)
    assert spread["sun_angle_rule"] == {"rule": "spread", "scale": 2.0}
    assert [light["sun_angle"] for light in spread["lights"]] == [0.6, 0.6]  # 2 x 0.3
    assert [light["sun_strength"] for light in light_list_document(LIGHT_SET, "p", "s", sun_angle_rule="hard")["lights"]] == [1.8682] * 2
    assert light_set_from_document(document) == LIGHT_SET


def test_writing_is_atomic_and_reads_back(tmp_path, monkeypatch):
    path = tmp_path / "lights.json"
    document = light_list_document(LIGHT_SET, "/probes/sky.exr", "cd" * 32)
    write_json_atomically(path, document)
    assert path.read_text(encoding="utf-8") == json.dumps(document, indent=1) + "\n"
    assert read_light_list(path) == document
    assert os.listdir(tmp_path) == ["lights.json"]
    with pytest.raises(TypeError):
        write_json_atomically(path, {"not json": object()})  # fails before anything is written
    renames = []
    with monkeypatch.context() as patch:
        patch.setattr(os, "replace", lambda source, target: renames.append((source, target)))
        write_bytes_atomically(path, b"{}")
    (source, target), = renames  # a hidden temporary beside the target, so the rename is atomic
    assert os.path.dirname(source) == str(tmp_path) and os.path.basename(source).startswith(".tmp-")
    with open(source, "rb") as written:
        assert target == str(path) and written.read() == b"{}"
    os.unlink(source)
    with monkeypatch.context() as patch:
        patch.setattr(os, "replace", full_disk)
        with pytest.raises(OSError, match="disk full"):
            write_bytes_atomically(path, b"{}")  # fails at the last step: the temporary file goes
    assert os.listdir(tmp_path) == ["lights.json"] and read_light_list(path) == document
    with pytest.raises(FileNotFoundError):
        write_bytes_atomically(tmp_path / "missing" / "lights.json", b"{}")


@pytest.mark.parametrize("number", [float("nan"), float("inf"), float("-inf")])
def test_nan_and_infinity_are_refused_and_the_old_file_kept(tmp_path, number):
    path = tmp_path / "lights.json"
    path.write_text("old", encoding="utf-8")
    with pytest.raises(ValueError, match="not JSON compliant"):
        write_json_atomically(path, {"total_rgb": [1.0, number, 3.0]})  # not JSON: no reader could use it
    assert path.read_text(encoding="utf-8") == "old" and os.listdir(tmp_path) == ["lights.json"]


@pytest.mark.parametrize("document", [None, {"done": ["sky.exr", "Ängsö.hdr"], "count": 3}, [1.5, "x"]])
def test_an_earlier_runs_ledger_reads_back_as_any_json_value(tmp_path, document):
    path = tmp_path / "summary.json"
    path.write_bytes(json.dumps(document, ensure_ascii=False).encode("utf-8"))
    assert read_earlier_json(path) == document


@pytest.mark.parametrize("contents, reason", [
    (None, "No such file or directory"),
    (b'{"done": [', "Expecting value"),
    (b'{"name": "\xc4ngs\xf6"}', "can't decode byte 0xc4"),  # Latin-1, not UTF-8
])
def test_an_unreadable_ledger_is_one_line_naming_the_file_and_the_way_out(tmp_path, contents, reason):
    path = tmp_path / "summary.json"
    if contents is not None:
        path.write_bytes(contents)
    with pytest.raises(ValueError) as raised:
        read_earlier_json(path)
    message = str(raised.value)
    assert message.startswith(f"cannot read {path} (") and message.endswith("); pass --force to start afresh")
    assert reason in message and "\n" not in message and raised.value.__cause__ is None


def full_disk(source, target):
    raise OSError("disk full")


@pytest.mark.parametrize("change, message", [
    ({"format": "something-else"}, "not a median-cut-lights file"),
    ({"version": 2}, "version 2 is newer than this reader (1)"),
    ({"count": 3}, "count does not match the number of lights"),
])
def test_the_reader_refuses_what_it_cannot_trust(tmp_path, change, message):
    path = tmp_path / "lights.json"
    path.write_text(json.dumps(light_list_document(LIGHT_SET, "p", "s") | change), encoding="utf-8")
    with pytest.raises(ValueError) as error:
        read_light_list(path)
    assert str(error.value) == f"{path}: {message}"


def test_the_reader_takes_a_document_without_a_version_and_ignores_unknown_keys(tmp_path):
    path = tmp_path / "lights.json"
    document = light_list_document(LIGHT_SET, "p", "s") | {"future_key": 1}
    del document["version"]
    path.write_text(json.dumps(document), encoding="utf-8")
    assert read_light_list(path) == document


def test_a_light_set_reads_back_with_its_horizon_split_and_an_older_document_with_the_defaults():
    split = LightSet(lights=[LIGHT], width=8, height=4, method="median-cut", strength_scale=1.0,
                     rotation_euler_deg=(0.0, 0.0, 0.0), horizon_split=True)
    assert light_set_from_document(light_list_document(split, "p", "s")) == split
    # written before horizon splits and spread angles: no horizon split, spread 0
    older = light_list_document(split, "p", "s")
    del older["horizon_split"]
    for light in older["lights"]:
        del light["spread_angle"]
    light_set = light_set_from_document(older)
    assert light_set.horizon_split is False
    assert light_set.lights == [replace(LIGHT, spread_angle=0.0)]
