"""Strengths at the ends of the doubles, in every format: what is written reads back to float precision
in pxr and in the JSON a glTF reader parses, and what no format holds is one line, with nothing written."""

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from pxr import UsdLux

from addon.core.extract import extract_lights
from addon.core.light_formats import require_blender_suns_hold, require_readable, write_light_list
from addon.core.light_list import light_list_document
from addon.core.probe import ProbeError, prepare_radiance
from tests.conftest import REPO
from tests.exr_files import write_exr
from tests.light_list_checks import usd_lights

FLOAT_PRECISION = 2.0 ** -22  # a few float32 roundings, of a light's brightest channel


def probe_pixels(brightest=300.0):
    pixels = np.random.default_rng(3).random((32, 64, 3), dtype=np.float32) * 0.01
    pixels[4, 40] = (brightest, 0.8 * brightest, 0.6 * brightest)
    return pixels


def document_at(strength, sun_angle_rule="region"):
    light_set = extract_lights(prepare_radiance(probe_pixels()), 6, strength_scale=strength)
    return light_list_document(light_set, "/probes/sky.exr", "ab" * 32, sun_angle_rule=sun_angle_rule,
                               extra={"irradiance_error": {"rms": 0.1, "max": 0.2}})


def assert_each_light_within_float_precision(read, document):
    for got, light in zip(read, document["lights"]):
        rgb = np.asarray(light["rgb"])
        assert np.all(np.abs(np.asarray(got) - rgb) <= FLOAT_PRECISION * rgb.max()), (got, rgb)


@pytest.mark.parametrize("strength", [1e40, 1e-50, 3e38, 1e300, 1e-300, 1e307])
@pytest.mark.parametrize("name", ["lights.usda", "lights.usdc"])
def test_usd_at_any_strength_reads_back_in_pxr_through_its_exposure(tmp_path, strength, name):
    """UsdLux: a reader multiplies intensity by 2^exposure, and both are float32: at 1e40 the
    intensity alone would be inf, at 1e-50 zero. pxr reads back every light's rgb (times the cone's
    mean cosine, the normalised sun's irradiance at normal incidence) to float precision, and
    where the Strength fits a float32 it is the intensity itself, with no exposure written."""
    document = document_at(strength)
    write_light_list(tmp_path / name, document)
    stage, lights = usd_lights(tmp_path / name)  # held: its prims die with it
    read = []
    for prim, intensity, color, angle, _ in lights:
        exposure = UsdLux.DistantLight(prim).GetExposureAttr()
        assert exposure.HasAuthoredValue() == (not 1.2e-38 < intensity * 2.0 ** exposure.Get() < 3.4e38)
        mean_cosine = (1.0 + math.cos(math.radians(angle) / 2.0)) / 2.0
        read.append(np.ldexp(intensity * color.astype(np.float64), int(exposure.Get())) / mean_cosine)
    assert_each_light_within_float_precision(read, document)


@pytest.mark.parametrize("strength", [1e-300, 1e-50, 1e40, 1e300, 1e305])
@pytest.mark.parametrize("name", ["lights.gltf", "lights.json"])
def test_gltf_and_json_at_any_strength_they_hold_read_back(tmp_path, strength, name):
    document = document_at(strength)
    write_light_list(tmp_path / name, document)
    data = json.loads((tmp_path / name).read_text())
    if name.endswith(".json"):
        read = [light["rgb"] for light in data["lights"]]
    else:
        read = [np.multiply(light["intensity"] / 683.0, light["color"])
                for light in data["extensions"]["KHR_lights_punctual"]["lights"]]
    assert_each_light_within_float_precision(read, document)


def test_gltf_refuses_lights_whose_lux_would_overflow_and_writes_nothing(tmp_path):
    """glTF stores 683 lm/W x the brightest channel: beyond 2.6e305 W/m^2 that is inf, not JSON."""
    document = document_at(1e306)
    first = next(index for index, light in enumerate(document["lights"]) if 683.0 * max(light["rgb"]) == math.inf)
    assert all(math.isfinite(c) for light in document["lights"] for c in light["rgb"])
    for name in ("lights.gltf", "lights.glb"):
        with pytest.raises(ProbeError) as refused:
            write_light_list(tmp_path / name, document)
        assert str(refused.value).startswith(f"glTF 2.0 cannot hold light {first}'s irradiance rgb (")
        assert str(refused.value).endswith("): it would read back as (inf, inf, inf); use a strength nearer 1, "
                                           "or another format")
    assert os.listdir(tmp_path) == []
    write_light_list(tmp_path / "lights.json", document)  # JSON holds it: every number is a finite double
    write_light_list(tmp_path / "lights.usda", document)  # and so does USD, through its exposure
    assert sorted(os.listdir(tmp_path)) == ["lights.json", "lights.usda"]


@pytest.mark.parametrize("key", ["json", "usd", "gltf"])
def test_no_format_is_given_a_number_that_is_not_finite(tmp_path, key):
    document = document_at(1.0)
    document["irradiance_error"]["rms"] = math.nan
    with pytest.raises(ProbeError) as refused:
        require_readable(document, key)
    assert str(refused.value) == "the light list's irradiance_error.rms is nan, which no format holds; use a " \
                                 "strength nearer 1"
    document["irradiance_error"]["rms"] = 0.1
    document["lights"][2]["rgb"][1] = math.inf
    with pytest.raises(ProbeError, match=r"^the light list's lights\[2\]\.rgb\[1\] is inf, "):
        require_readable(document, key)


def test_blender_suns_hold_what_a_float32_holds():
    """A float32 holds 3.4e38 at most, and keeps its 24 bits down to 1.2e-38 only."""
    require_blender_suns_hold(document_at(1e30))
    for strength, read in [(1e39, "(inf, inf, inf)"), (1e-48, "(0, 0, 0)"), (1e-42, "(")]:
        with pytest.raises(ProbeError) as refused:
            require_blender_suns_hold(document_at(strength))
        assert re.match(r"Blender's sun lamps cannot hold light \d+'s irradiance rgb \(", str(refused.value))
        assert f"it would read back as {read}" in str(refused.value), str(refused.value)


@pytest.mark.parametrize("strength, message", [
    (1e-320, "strength 1e-320 makes the lights' irradiance underflow below 2.23e-308, where numbers lose their "
             "digits; use a larger strength"),
    (5e-324, "strength 5e-324 makes the lights' irradiance underflow below 2.23e-308"),
    (1e306, None), (1e-300, None),
    (1.5e308, "strength 1.5e+308 makes the lights' irradiance overflow to infinity; use a smaller strength"),
])
def test_strengths_whose_lights_lose_their_digits_are_refused(strength, message):
    """A light's rgb is strength x its region's sum: below the smallest normal double it keeps only a
    few of its 53 bits (subnormal), beyond the largest it is inf; the total of the lights, too."""
    radiance = prepare_radiance(probe_pixels())
    if message is None:
        light_set = extract_lights(radiance, 6, strength_scale=strength)
        assert all(np.isfinite(light_set.total_rgb))
        return
    with pytest.raises(ProbeError) as refused:
        extract_lights(radiance, 6, strength_scale=strength)
    assert str(refused.value).startswith(message)


def test_a_total_that_would_overflow_is_refused_though_each_light_is_finite():
    radiance = prepare_radiance(np.ones((8, 16, 3), np.float32))
    strength = 1.79e308 / 8.0  # each of the 8 lights 4 pi / 8 x 2.2e307 = 3.5e307, their total 2.8e308: inf
    with pytest.raises(ProbeError, match="overflow to infinity"):
        extract_lights(radiance, 8, strength_scale=strength)


# --- as a user runs them ---------------------------------------------------------------------

def run_command(*arguments):
    return subprocess.run([sys.executable, "-m", "addon", *map(str, arguments)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


@pytest.fixture
def probe(tmp_path):
    return write_exr(tmp_path / "probe.exr", probe_pixels())


@pytest.mark.parametrize("strength, name, message", [
    ("1e306", "lights.gltf", "glTF 2.0 cannot hold light "),
    ("1e306", "lights.glb", "glTF 2.0 cannot hold light "),
    ("1e-320", "lights.json", "strength 1e-320 makes the lights' irradiance underflow"),
    ("4e-324", "lights.usda", "strength 5e-324 makes the lights' irradiance underflow"),
    ("1.7976931348623157e308", "lights.json", "strength 1.7976931348623157e+308 makes the lights' irradiance "
                                              "overflow to infinity"),
])
def test_extract_refuses_a_strength_the_format_cannot_hold_in_one_line_and_writes_nothing(tmp_path, probe, strength,
                                                                                          name, message):
    out = tmp_path / "out"
    out.mkdir()
    result = run_command("extract", probe, "-n", 6, "--strength", strength, "-o", out / name, "--overlay",
                         out / "regions.png")
    assert result.returncode == 1 and result.stdout == "", result.stderr
    [line] = result.stderr.splitlines()
    assert line.startswith(f"error: {message}"), line
    assert os.listdir(out) == []


def test_extract_at_1e40_writes_usd_pxr_reads_and_the_error_of_strength_1(tmp_path, probe):
    for strength in ("1", "1e40"):
        result = run_command("extract", probe, "-n", 6, "--strength", strength, "-o", tmp_path / f"{strength}.usda")
        assert result.returncode == 0, result.stderr
        result = run_command("extract", probe, "-n", 6, "--strength", strength, "-o", tmp_path / f"{strength}.json")
        assert result.returncode == 0, result.stderr
    plain, strong = (json.loads((tmp_path / f"{strength}.json").read_text()) for strength in ("1", "1e40"))
    assert strong["irradiance_error"]["rms"] == pytest.approx(plain["irradiance_error"]["rms"], rel=1e-12)
    stage, lights = usd_lights(tmp_path / "1e40.usda")  # held: its prims die with it
    exposures = [UsdLux.DistantLight(prim).GetExposureAttr().Get() for prim, *_ in lights]
    assert max(exposures) > 100
    for (_, intensity, _, _, _), exposure, light in zip(lights, exposures, strong["lights"]):
        assert np.isclose(intensity * 2.0 ** exposure, light["sun_strength"], rtol=1e-7)


def test_extract_many_reports_a_probe_glTF_cannot_hold_and_does_the_others(tmp_path):
    """At strength 1e306 the bright probe's lights are beyond glTF's lux, the dim one's are not: one
    line for the bright probe in the summary and at the end, the dim probe's light list written."""
    library = tmp_path / "library"
    library.mkdir()
    write_exr(library / "bright.exr", probe_pixels())
    write_exr(library / "dim.exr", probe_pixels(brightest=0.01) * 0.01)
    out = tmp_path / "out"
    result = run_command("extract-many", library, "-n", 4, "--format", "gltf", "--strength", "1e306", "--out", out)
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    summary = {entry["probe"]: entry for entry in json.loads((out / "summary.json").read_text())["probes"]}
    assert summary["dim.exr"]["error"] is None and (out / "dim.gltf").is_file()
    bright = library / "bright.exr"
    assert summary["bright.exr"]["error"].startswith(f"{bright}: glTF 2.0 cannot hold light ")
    assert not (out / "bright.gltf").exists()
    assert any(line.startswith(f"bad probe: {bright}: glTF 2.0 cannot hold light ")
               for line in result.stderr.splitlines())


@pytest.mark.parametrize("weights, message", [
    (("1e308", "1e308"), "error: the weight of probe 1, 1e+308, is beyond what single-precision pixels are mixed"),
    (("5e-324", "1"), "error: the weight of probe 1, 5e-324, is beyond what single-precision pixels are mixed"),
    (("3e38", "3e38"), "error: the weighted probes overflow (their radiance times their weight passes 3.4e38)"),
])
def test_extract_refuses_weights_a_mix_cannot_hold_in_one_line(tmp_path, probe, weights, message):
    """Probes lit together are mixed in single precision: a weight beyond it, or a mix beyond it, is one
    line (overflowing used to print NumPy's warning too)."""
    second = write_exr(tmp_path / "second.exr", probe_pixels(brightest=2.0))
    result = run_command("extract", probe, second, "--weights", *weights, "-n", 4, "-o", tmp_path / "lights.json")
    assert result.returncode == 1 and result.stdout == ""
    [line] = result.stderr.splitlines()
    assert line.startswith(message), line
    assert not (tmp_path / "lights.json").exists()
