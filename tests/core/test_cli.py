"""The command line as a user runs it: a subprocess, its exit code, its one-line errors, its files."""

import json
import os
import stat
import subprocess
import sys
import threading

import numpy as np
import pytest

from addon.core.irradiance import ProbeIrradiance, irradiance_error
from addon.core.light_list import light_set_from_document
from addon.core.probe_file import read_probe_pixels
from addon.core.sphere import euler_xyz_matrix
from tests.conftest import REPO
from tests.core import oracles
from tests.core.invariants import exact_total
from tests.exr_files import write_exr

LIGHT_KEYS = {"direction", "rgb", "strength", "color", "solid_angle", "angle", "spread_angle", "sun_angle", "sun_strength",
              "region", "centroid_px"}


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
    expected_error = irradiance_error(ProbeIrradiance(pixels), light_set_from_document(document))  # the lights written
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


def test_fit_method_is_recorded_keeps_the_total_and_says_it_makes_no_horizon_split(tmp_path, probe):
    output = tmp_path / "fit.gltf"
    result = run_cli("extract", probe, "-n", 4, "-o", tmp_path / "fit.json", "--method", "fit", "--horizon-split")
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip() == "warning: the fit method places its lights freely: no horizon split"
    document = json.loads((tmp_path / "fit.json").read_text())
    assert document["method"] == "fit" and document["count"] == 4 and document["horizon_split"] is False
    pixels = oracles.pixel_solid_angles(32, 64)[..., None] * read_probe_pixels(probe).astype(np.float64)
    np.testing.assert_allclose(document["total_rgb"], pixels.sum(axis=(0, 1)), rtol=1e-9)
    assert all(min(light["rgb"]) >= 0.0 for light in document["lights"])
    assert run_cli("extract", probe, "-n", 4, "-o", output, "--method", "fit").returncode == 0
    too_many = run_cli("extract", probe, "-n", 65, "-o", output, "--method", "fit")
    assert too_many.returncode != 0 and too_many.stderr.strip() == (
        "error: the fit method places at most 64 lights, got 65; use the variance cut for more")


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


def test_a_probe_whose_name_is_not_utf8_is_one_line_not_a_crash(tmp_path, probe):
    """The OpenEXR binding crashed the process (a segmentation fault) on a path holding bytes that are not UTF-8."""
    latin1 = os.fsencode(tmp_path) + b"/caf\xe9.exr"  # Latin-1, as an old archive may name it
    try:
        with open(latin1, "wb") as stream:
            stream.write(open(probe, "rb").read())
    except OSError:  # a file system that takes UTF-8 names only (macOS)
        pytest.skip("this file system takes UTF-8 names only")
    result = subprocess.run([sys.executable, "-m", "addon", "extract", latin1, "-n", "4", "-o", tmp_path / "out.json"],
                            cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [  # stderr shows the byte as the escape of its surrogate
        f"error: {tmp_path}/caf\\udce9.exr: its path is not valid UTF-8, which the image libraries, USD and "
        "Dask cannot take; rename it"]
    assert not (tmp_path / "out.json").exists()


@pytest.mark.parametrize("output, overlay, message", [
    ("", None, "-o: no file name given; name the file to write"),
    ("lights.json", "", "--overlay: no file name given; name the file to write"),
    ("new-folder/", None, "new-folder/: is a folder, expected a file name"),
    ("lights.json", "here/", "here/: is a folder, expected a file name"),
])
def test_an_output_name_that_names_no_file_is_one_line(tmp_path, probe, output, overlay, message):
    """An empty name used to be written into the current folder's path ("Is a directory"), an empty
    --overlay ignored, and a name ending in / written as a file of the folder's name."""
    work = tmp_path / "work"
    work.mkdir()
    (work / "here").mkdir()
    result = subprocess.run([sys.executable, "-m", "addon", "extract", probe, "-n", "4", "-o", output,
                             *(["--overlay", overlay] if overlay is not None else [])], cwd=work,
                            env={**os.environ, "PYTHONPATH": REPO}, capture_output=True, text=True, timeout=120)
    assert result.returncode == 1 and result.stderr == f"error: {message}\n", result.stderr
    assert sorted(os.listdir(work)) == ["here"] and os.listdir(work / "here") == []


def test_force_aspect_accepts_a_non_lat_long_image(tmp_path):
    source = write_exr(tmp_path / "square.exr", np.ones((16, 16, 3)))
    result = run_cli("extract", source, "-n", 4, "-o", tmp_path / "l.json", "--force-aspect")
    assert result.returncode == 0, result.stderr


def test_help_explains_the_options():
    result = run_cli("extract", "--help")
    assert result.returncode == 0
    for option in ("--count", "--overlay", "--rotation", "--strength", "--force-aspect", "bundled:NAME"):
        assert option in result.stdout


def one_error_line(result):
    assert result.returncode == 1, result.stdout + result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


@pytest.mark.parametrize("case, message", [
    ("output_is_probe", "is the probe"),
    ("overlay_is_probe", "is the probe"),
    ("overlay_is_output", "are the same file"),
    ("output_spelled_otherwise", "is the probe"),
    ("output_symlink_to_probe", "is the probe"),
    ("output_hard_link_to_probe", "is the probe"),
    ("output_through_linked_folder", "is the probe"),
    ("overlay_symlink_to_output", "are the same file"),
    ("output_is_second_probe", "is the probe"),
])
def test_no_output_may_overwrite_a_probe_or_another_output(tmp_path, probe, case, message):
    second = write_exr(tmp_path / "second.exr", np.ones((32, 64, 3)))
    output, overlay, probes = tmp_path / "lights.json", None, [probe]
    if case == "output_is_probe":
        output = probe
    elif case == "overlay_is_probe":
        overlay = probe
    elif case == "overlay_is_output":
        overlay = output
    elif case == "output_spelled_otherwise":
        output = os.path.join(tmp_path, ".", "..", tmp_path.name, "probe.exr")
    elif case == "output_symlink_to_probe":
        output = tmp_path / "link.json"
        output.symlink_to(probe)
    elif case == "output_hard_link_to_probe":
        output = tmp_path / "hard.json"
        os.link(probe, output)
    elif case == "output_through_linked_folder":
        (tmp_path / "alias").symlink_to(tmp_path)
        output = tmp_path / "alias" / "probe.exr"
    elif case == "overlay_symlink_to_output":
        overlay = tmp_path / "regions.png"
        overlay.symlink_to(output)  # dangling until -o is written
    elif case == "output_is_second_probe":
        probes, output = [probe, second], second
    before = {name: (tmp_path / name).read_bytes() for name in ("probe.exr", "second.exr")}
    listing = sorted(os.listdir(tmp_path))
    result = run_cli("extract", *probes, "-n", 4, "-o", output, *(["--overlay", overlay] if overlay else []))
    assert message in one_error_line(result)
    assert {name: (tmp_path / name).read_bytes() for name in before} == before
    assert sorted(os.listdir(tmp_path)) == listing


@pytest.mark.parametrize("arguments, message", [
    (["--rotation", "nan", "0", "0"], "argument --rotation: 'nan' is not a finite number"),
    (["--rotation", "0", "inf", "0"], "argument --rotation: 'inf' is not a finite number"),
    (["--strength", "inf"], "argument --strength: 'inf' is not a finite number"),
    (["--strength", "nan"], "argument --strength: 'nan' is not a finite number"),
    (["--strength", "0"], "argument --strength: '0' is not a positive number"),
    (["--strength", "-2"], "argument --strength: '-2' is not a positive number"),
    (["--weights", "nan"], "argument --weights: 'nan' is not a finite number"),
    (["-n", "x"], "argument -n/--count: invalid int value: 'x'"),
    (["-n", "4.5"], "argument -n/--count: invalid int value: '4.5'"),
])
def test_bad_numbers_are_one_line_before_anything_is_read(tmp_path, probe, arguments, message):
    output = tmp_path / "lights.json"
    result = run_cli("extract", probe, "-n", 4, "-o", output, *arguments)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"python -m addon extract: error: {message}"), result.stderr
    assert not output.exists()


def test_an_overflowing_strength_is_refused_and_json_never_holds_infinity(tmp_path, probe):
    output = tmp_path / "lights.json"
    assert "overflow" in one_error_line(run_cli("extract", probe, "-n", 4, "-o", output, "--strength", "1e308"))
    assert not output.exists()


def test_a_missing_argument_still_shows_the_usage(tmp_path, probe):
    result = run_cli("extract", probe)
    assert result.returncode == 2
    assert result.stderr.startswith("usage: python -m addon extract") and "required: -o/--output" in result.stderr
    result = run_cli("extract", probe, "-o", tmp_path / "l.json", "-n")
    assert result.returncode == 2 and "usage:" in result.stderr and "expected one argument" in result.stderr


def test_several_probes_are_lit_together_with_their_weights(tmp_path, probe):
    small = np.random.default_rng(9).random((16, 32, 3), dtype=np.float32)
    small[2, 5] = (90.0, 10.0, 10.0)
    second = write_exr(tmp_path / "small.exr", small)
    first_total, second_total = (exact_total(read_probe_pixels(path)) for path in (probe, second))
    output = tmp_path / "mixed.json"
    result = run_cli("extract", probe, second, "--weights", 0.25, 3, "--rotation", 0, 0, 90, "--strength", 2,
                     "-n", 16, "-o", output, "--overlay", tmp_path / "mixed.png")
    assert result.returncode == 0, result.stderr
    assert "0.25 x" in result.stdout and "3 x" in result.stdout
    document = json.loads(output.read_text())
    assert document["source"]["path"] == probe and (document["source"]["width"], document["source"]["height"]) == (64, 32)
    assert [(s["path"], s["weight"], s["width"]) for s in document["sources"]] == [(probe, 0.25, 64), (second, 3, 32)]
    assert document["rotation_euler_deg"] == [0, 0, 90] and document["count"] == 16
    np.testing.assert_allclose(document["total_rgb"], 2 * (0.25 * first_total + 3 * second_total), rtol=1e-5)
    mismatch = run_cli("extract", probe, second, "--weights", 1, "-n", 4, "-o", tmp_path / "x.json")
    assert "--weights: 1 weight(s) for 2 probe(s)" in one_error_line(mismatch)


def test_a_pipe_or_device_output_is_written_into_not_replaced(tmp_path, probe):
    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)
    received = []
    reader = threading.Thread(target=lambda: received.append(pipe.read_bytes()))
    reader.start()
    result = run_cli("extract", probe, "-n", 4, "-o", pipe)
    reader.join(timeout=60)
    assert result.returncode == 0, result.stderr
    assert stat.S_ISFIFO(os.stat(pipe).st_mode)
    assert json.loads(received[0])["count"] == 4


def run_cli_with_address_space(limit_bytes, *arguments):
    """run_cli under an address-space limit (ulimit -v), as on a machine short of memory."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))

    return subprocess.run([sys.executable, "-m", "addon", *map(str, arguments)], cwd=REPO, capture_output=True,
                          text=True, timeout=120, preexec_fn=limit)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="address-space limits and /proc are Linux's")
def test_a_probe_larger_than_free_memory_is_one_line_saying_how_much(tmp_path):
    huge = tmp_path / "huge.hdr"
    with open(huge, "wb") as handle:  # a plausible size for its header: sparse, it takes no disk
        handle.write(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 30000 +X 60000\n")
        handle.truncate(30000 * 60000 * 4)
    result = run_cli_with_address_space(3 * 2**30, "extract", huge, "-n", 4, "-o", tmp_path / "lights.json")
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.startswith("error: ") and result.stderr.count("\n") == 1
    assert "needs 20.12 GiB of memory, more than is free" in result.stderr
    assert "file" not in result.stderr.split(":", 2)[2]  # memory is named as the cause, not the file
    assert sorted(os.listdir(tmp_path)) == ["huge.hdr"]


def test_running_out_of_memory_while_extracting_is_one_line(monkeypatch, tmp_path, probe, capsys):
    from addon import cli
    from addon.core import pipeline

    def exhausted(*arguments, **options):
        raise MemoryError("Unable to allocate 1.50 GiB for an array with shape (8192, 16384, 3) and data type float32")

    monkeypatch.setattr(pipeline, "extract_lights", exhausted)
    assert cli.main(["extract", str(probe), "-n", "4", "-o", str(tmp_path / "lights.json")]) == 1
    out, err = capsys.readouterr()
    assert out == "" and err == ("error: out of memory: Unable to allocate 1.50 GiB for an array with shape "
                                 "(8192, 16384, 3) and data type float32\n")
    assert not (tmp_path / "lights.json").exists()


def test_a_folder_as_probe_is_named_a_folder(tmp_path):
    result = run_cli("extract", tmp_path, "-n", 4, "-o", tmp_path / "lights.json")
    assert result.returncode == 1 and result.stderr == f"error: {tmp_path}: is a folder, not an image file\n"


def test_the_front_door_lists_the_commands_and_refuses_an_unknown_one_in_one_line():
    listed = run_cli("--help")
    assert listed.returncode == 0
    assert "extract       split a probe into N lights" in listed.stdout
    assert "extract-many  a light list for every probe under a folder" in listed.stdout
    unknown = run_cli("extrakt", "-n", 4)
    assert unknown.returncode == 2 and unknown.stderr == (
        "python -m addon: error: argument COMMAND: invalid choice: 'extrakt' (choose from 'extract', "
        "'extract-many')\n")
    nothing = run_cli()
    assert nothing.returncode == 2 and nothing.stderr.endswith("error: the following arguments are required: COMMAND\n")
    own_help = run_cli("extract-many", "--help")
    assert own_help.returncode == 0 and own_help.stdout.startswith("usage: python -m addon extract-many ")
