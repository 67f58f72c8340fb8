"""The command line writes USD and glTF: the suffix picks the format, --format overrides it."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO
from tests.exr_files import write_exr
from tests.light_list_checks import usd_lights


def run_cli(*arguments, env=None):
    return subprocess.run([sys.executable, "-m", "addon", *map(str, arguments)], cwd=REPO, capture_output=True,
                          text=True, timeout=120, env=env)


@pytest.fixture
def probe(tmp_path):
    pixels = np.random.default_rng(8).random((32, 64, 3), dtype=np.float32)
    pixels[20, 10] = (50.0, 400.0, 90.0)
    return write_exr(tmp_path / "probe.exr", pixels)


@pytest.fixture
def json_lights(tmp_path, probe):
    result = run_cli("extract", probe, "-n", 8, "-o", tmp_path / "lights.json")
    assert result.returncode == 0, result.stderr
    return json.loads((tmp_path / "lights.json").read_text())


@pytest.mark.parametrize("name", ["lights.usda", "lights.usdc", "lights.usd"])
def test_usd_by_suffix_holds_the_same_lights_as_the_json(tmp_path, probe, json_lights, name):
    result = run_cli("extract", probe, "-n", 8, "-o", tmp_path / name)
    assert result.returncode == 0, result.stderr
    assert name in result.stdout
    _, lights = usd_lights(tmp_path / name)
    np.testing.assert_allclose([intensity * color for _, intensity, color, _, _ in lights],  # normal incidence
                               [np.asarray(light["rgb"]) * (1.0 + np.cos(light["sun_angle"] / 2.0)) / 2.0
                                for light in json_lights["lights"]], rtol=1e-6)
    np.testing.assert_allclose([direction for *_, direction in lights],
                               [light["direction"] for light in json_lights["lights"]], atol=1e-6)


@pytest.mark.parametrize("name, binary", [("lights.gltf", False), ("lights.glb", True)])
def test_gltf_by_suffix(tmp_path, probe, json_lights, name, binary):
    result = run_cli("extract", probe, "-n", 8, "-o", tmp_path / name)
    assert result.returncode == 0, result.stderr
    data = (tmp_path / name).read_bytes()
    assert data.startswith(b"glTF") == binary
    gltf = json.loads(data[20:] if binary else data)
    lights = gltf["extensions"]["KHR_lights_punctual"]["lights"]
    np.testing.assert_allclose([np.multiply(light["intensity"] / 683, light["color"]) for light in lights],
                               [light["rgb"] for light in json_lights["lights"]], rtol=1e-12)


def test_format_option_overrides_the_suffix(tmp_path, probe):
    assert run_cli("extract", probe, "-n", 4, "-o", tmp_path / "a.json", "--format", "gltf").returncode == 0
    assert run_cli("extract", probe, "-n", 4, "-o", tmp_path / "b.glb", "--format", "json").returncode == 0
    assert run_cli("extract", probe, "-n", 4, "-o", tmp_path / "c.usdc", "--format", "usd").returncode == 0
    assert json.loads((tmp_path / "a.json").read_text())["asset"]["version"] == "2.0"
    assert json.loads((tmp_path / "b.glb").read_text())["format"] == "median-cut-lights"
    assert (tmp_path / "c.usdc").read_bytes().startswith(b"PXR-USDC")


@pytest.mark.parametrize("name", ["x.json", "x.lights", "x"])
def test_usd_under_a_name_usd_cannot_open_is_one_line_before_any_work(tmp_path, probe, name):
    output = tmp_path / "out" / name
    output.parent.mkdir()
    result = run_cli("extract", probe, "-n", 4, "-o", output, "--format", "usd",
                     "--overlay", tmp_path / "out" / "o.png")
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.splitlines() == [f"error: {output}: USD tools open a file by its suffix and would not open "
                                          "this one; name the file .usda, .usdc or .usd"]
    assert os.listdir(output.parent) == []


def test_usd_without_pxr_is_one_line_and_no_file(tmp_path, probe):
    blocker = tmp_path / "no_pxr"
    (blocker / "pxr").mkdir(parents=True)
    (blocker / "pxr" / "__init__.py").write_text("raise ImportError('pxr is blocked for this test')\n")
    env = {**os.environ, "PYTHONPATH": str(blocker)}
    (tmp_path / "out").mkdir()
    result = run_cli("extract", probe, "-n", 4, "-o", tmp_path / "out" / "lights.usda", env=env)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"error: {tmp_path / 'out' / 'lights.usda'}: writing USD needs the pxr module (Blender ships it; in plain "
        "Python pip install usd-core), and importing it failed: pxr is blocked for this test"]
    assert os.listdir(tmp_path / "out") == []
    assert run_cli("extract", probe, "-n", 4, "-o", tmp_path / "out" / "lights.gltf", env=env).returncode == 0


def test_help_names_the_formats():
    result = run_cli("extract", "--help")
    for text in ("--format", ".usda", ".usdc", ".gltf", ".glb", "usd-core"):
        assert text in result.stdout
