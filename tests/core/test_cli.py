"""The command line as a user runs it: a subprocess, its exit code, its one-line errors, its files."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from addon.core.irradiance import ProbeIrradiance, irradiance_error
from tests.conftest import REPO
from tests.core import oracles
from tests.exr_files import write_exr
from tests.light_documents import light_set_of

LIGHT_KEYS = {"direction", "rgb", "strength", "color", "solid_angle", "angle", "region", "centroid_px"}


def run_cli(*arguments):
    return subprocess.run([sys.executable, "-m", "addon", *map(str, arguments)], cwd=REPO,
                          capture_output=True, text=True, timeout=120)


@pytest.fixture
def probe(tmp_path):
    pixels = np.random.default_rng(3).random((32, 64, 3), dtype=np.float32)
    pixels[4, 40] = (300.0, 250.0, 200.0)
    return write_exr(tmp_path / "probe.exr", pixels)


def test_extract_writes_the_documented_json_and_overlay(tmp_path, probe):
    result = run_cli("extract", probe, "-n", 20, "-o", tmp_path / "lights.json", "--overlay", tmp_path / "r.png")
    assert result.returncode == 0, result.stderr
    assert "20 lights" in result.stdout
    document = json.loads((tmp_path / "lights.json").read_text())
    assert {"format", "version", "source", "method", "count", "strength_scale", "rotation_euler_deg",
            "total_rgb", "lights"} <= set(document)
    assert document["format"] == "median-cut-lights" and document["version"] == 1
    assert document["source"]["width"] == 64 and document["source"]["height"] == 32
    assert len(document["source"]["sha256"]) == 64 and os.path.isabs(document["source"]["path"])
    assert document["count"] == len(document["lights"]) == 20 and document["method"] == "median-cut"
    assert all(set(light) == LIGHT_KEYS for light in document["lights"])
    pixels = np.random.default_rng(3).random((32, 64, 3), dtype=np.float32)
    pixels[4, 40] = (300.0, 250.0, 200.0)  # the fixture's probe
    expected_error = irradiance_error(ProbeIrradiance(pixels), light_set_of(document))  # of the lights it wrote
    assert document["irradiance_error"] == pytest.approx(expected_error, rel=1e-12)
    assert f"irradiance error rms {expected_error['rms']:.2%}, max {expected_error['max']:.2%}" in result.stdout
    total = (pixels.astype(np.float64) * oracles.pixel_solid_angles(32, 64)[:, :, None]).sum(axis=(0, 1))
    np.testing.assert_allclose(document["total_rgb"], total, rtol=1e-12)
    png = (tmp_path / "r.png").read_bytes()
    assert png.startswith(b"\x89PNG") and int.from_bytes(png[16:20], "big") == 64
    assert sorted(os.listdir(tmp_path)) == ["lights.json", "probe.exr", "r.png"]


def test_rotation_and_strength_options(tmp_path, probe):
    run_cli("extract", probe, "-n", 8, "-o", tmp_path / "plain.json")
    result = run_cli("extract", probe, "-n", 8, "-o", tmp_path / "turned.json",
                     "--rotation", 10, 20, 30, "--strength", 3)
    assert result.returncode == 0, result.stderr
    plain, turned = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("plain", "turned"))
    assert turned["rotation_euler_deg"] == [10, 20, 30] and turned["strength_scale"] == 3
    for a, b in zip(plain["lights"], turned["lights"]):
        assert np.allclose(oracles.euler_xyz(10, 20, 30) @ b["direction"], a["direction"])
        assert np.allclose(b["rgb"], 3 * np.array(a["rgb"]))


def test_variance_method_is_recorded_and_usually_closer(tmp_path, shared_probe):
    probe = shared_probe("debevec_latlong/grace_probe_latlong.hdr")
    errors = {}
    for method in ("median-cut", "variance"):
        output = tmp_path / f"{method}.json"
        result = run_cli("extract", probe, "-n", 64, "-o", output, "--method", method)
        assert result.returncode == 0, result.stderr
        document = json.loads(output.read_text())
        assert document["method"] == method and document["count"] == 64
        errors[method] = document["irradiance_error"]["rms"]
    assert errors["variance"] < errors["median-cut"] < 0.03


def test_bundled_default_probe_runs():
    pytest.importorskip("bpy")
    result = run_cli("extract", "bundled:forest", "-n", 4, "-o", os.devnull)
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize("case, message", [
    ("missing", "no such file"),
    ("text", "not an OpenEXR or Radiance .hdr image"),
    ("square", "is not a 2:1 lat-long"),
    ("nan", "1 pixel(s) are NaN or infinite"),
    ("black", "every pixel is black"),
    ("zero", "light count must be between 1 and 2048"),
    ("too_many", "light count must be between 1 and 2048"),
    ("unwritable", "does not exist"),
    ("bundled", "no bundled HDRI named 'nope'"),
])
def test_bad_input_gives_one_clear_line_and_no_output(tmp_path, probe, case, message):
    output = tmp_path / "out" / "lights.json"
    output.parent.mkdir()
    source, count = probe, 4
    if case == "missing":
        source = tmp_path / "absent.exr"
    elif case == "text":
        source = tmp_path / "notes.exr"
        source.write_text("hello")
    elif case == "square":
        source = write_exr(tmp_path / "square.exr", np.ones((16, 16, 3)))
    elif case == "nan":
        pixels = np.ones((16, 32, 3))
        pixels[3, 3, 0] = np.nan
        source = write_exr(tmp_path / "nan.exr", pixels)
    elif case == "black":
        source = write_exr(tmp_path / "black.exr", -np.ones((16, 32, 3)))
    elif case == "zero":
        count = 0
    elif case == "too_many":
        count = 2049
    elif case == "unwritable":
        output = tmp_path / "missing-folder" / "lights.json"
    elif case == "bundled":
        source = "bundled:nope"
    result = run_cli("extract", source, "-n", count, "-o", output, "--overlay", output.with_suffix(".png"))
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert not output.parent.exists() or os.listdir(output.parent) == []


def test_force_aspect_accepts_a_non_lat_long_image(tmp_path):
    source = write_exr(tmp_path / "square.exr", np.ones((16, 16, 3)))
    result = run_cli("extract", source, "-n", 4, "-o", tmp_path / "l.json", "--force-aspect")
    assert result.returncode == 0, result.stderr


def test_help_explains_the_options():
    result = run_cli("extract", "--help")
    assert result.returncode == 0
    for option in ("--count", "--overlay", "--rotation", "--strength", "--force-aspect", "bundled:NAME"):
        assert option in result.stdout
