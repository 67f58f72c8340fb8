"""extract-many on a small library of ../shared/hdri probes and a corrupt file: on a local Dask cluster,
then again (nothing to do), then after a probe and the settings change; and its file naming."""

import csv
import hashlib
import json
import os
import struct
import subprocess
import sys

import numpy as np
import pytest

from addon.core.probe_file import read_probe_pixels
from addon.extract_many import output_stems
from tests.conftest import REPO, SHARED_HDRI

PROBES = {"indoor/uffizi.hdr": "probulator/uffizi.hdr", "outdoor/pisa.hdr": "probulator/pisa.hdr",
          "outdoor/wells.hdr": "probulator/wells.hdr",
          "tiled.exr": "angular/uffizi_latlong_env-128_oiio-maketx-ref.exr"}


def extract_many(*arguments):
    return subprocess.run([sys.executable, "-m", "addon", "extract-many", *map(str, arguments)], capture_output=True,
                          text=True, timeout=300, cwd=REPO)


def rows(out):
    with open(out / "summary.csv", newline="", encoding="utf-8") as stream:
        return {row["probe"]: row for row in csv.DictReader(stream)}


def brute_force_total(path):
    """Σ L·Δω over every pixel, Δω = (2π/W)(π/H) sin θ at the pixel centre (docs/light-list-format.md,
    "Placing the lights in another renderer")."""
    pixels = np.asarray(read_probe_pixels(path), np.float64)[:, :, :3]
    height, width = pixels.shape[:2]
    theta = np.pi * (np.arange(height) + 0.5) / height
    solid_angle = (2 * np.pi / width) * (np.pi / height) * np.sin(theta)
    return (pixels * solid_angle[:, None, None]).sum(axis=(0, 1))


@pytest.fixture
def library(tmp_path):
    folder = tmp_path / "library"
    for name, shared in PROBES.items():
        if not os.path.isfile(os.path.join(SHARED_HDRI, shared)):
            pytest.skip(f"{shared} not in ../shared/hdri")
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).symlink_to(os.path.join(SHARED_HDRI, shared))
    (folder / "outdoor" / "broken.exr").write_bytes(b"\x76\x2f\x31\x01" + bytes(range(256)) * 4)
    (folder / "outdoor" / "README.txt").write_text("not a probe")
    return folder


def test_every_good_probe_is_done_the_corrupt_one_listed_and_a_rerun_does_nothing(library, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    result = extract_many(library, "-n", 16, "--out", out, "--overlay", "--workers", 2)
    assert result.returncode == 1, result.stderr
    assert "5 of 5 probes to extract" in result.stderr and "on 2 Dask worker(s)" in result.stderr
    assert "4 of 5 probes have light lists" in result.stderr
    assert f"bad probe: {library / 'outdoor' / 'broken.exr'}: not a readable EXR file" in result.stderr
    table = rows(out)
    assert sorted(table) == sorted([*PROBES, "outdoor/broken.exr"])
    assert table["outdoor/broken.exr"]["status"] == "bad probe" and table["outdoor/broken.exr"]["output"] == ""
    summary = json.loads((out / "summary.json").read_text())
    for name in PROBES:
        path = library / name
        row = table[name]
        assert row["status"] == "done" and row["error"] == ""
        document = json.loads((out / row["output"]).read_text())
        assert row["output"] == name.rsplit(".", 1)[0] + ".json"
        assert document["format"] == "median-cut-lights" and document["count"] == 16 == int(row["lights"])
        assert document["source"]["path"] == str(path)
        assert document["source"]["sha256"] == row["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert [float(row[f"irradiance_error_{k}"]) for k in ("rms", "max")] == [
            document["irradiance_error"]["rms"], document["irradiance_error"]["max"]]
        assert 0 < float(row["irradiance_error_rms"]) <= float(row["irradiance_error_max"]) < 1
        total = [float(row[f"total_{c}"]) for c in "rgb"]
        assert total == document["total_rgb"]
        if name.endswith(".hdr"):  # no negative pixels to clamp: the lights carry the probe's whole energy
            assert np.allclose(total, brute_force_total(path), rtol=1e-6)
        assert float(row["total_irradiance"]) == pytest.approx(np.dot([0.2126, 0.7152, 0.0722], total))
        assert float(row["seconds"]) > 0
        png = (out / row["overlay"]).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert struct.unpack(">II", png[16:24]) == (document["source"]["width"], document["source"]["height"])
    assert [entry["probe"] for entry in summary["probes"]] == sorted(table)

    written = {path: path.stat().st_mtime_ns for path in out.rglob("*") if path.is_file()}
    again = extract_many(library, "-n", 16, "--out", out, "--overlay")
    assert again.returncode == 1
    assert "0 of 5 probes to extract" in again.stderr
    assert {path: path.stat().st_mtime_ns for path in out.rglob("*") if path.is_file()} == written

    (library / "outdoor" / "pisa.hdr").unlink()  # another file under the same name, and one probe made bad
    (library / "outdoor" / "pisa.hdr").symlink_to(os.path.join(SHARED_HDRI, "probulator", "ennis.hdr"))
    changed = extract_many(library, "-n", 16, "--out", out, "--overlay")
    assert "1 of 5 probes to extract" in changed.stderr
    assert json.loads((out / "outdoor" / "pisa.json").read_text())["source"]["sha256"] == hashlib.sha256(
        (library / "outdoor" / "pisa.hdr").read_bytes()).hexdigest()
    fewer = extract_many(library, "-n", 8, "--out", out)
    assert "5 of 5 probes to extract" in fewer.stderr
    assert json.loads((out / "indoor" / "uffizi.json").read_text())["count"] == 8


def test_a_summary_of_something_else_or_a_missing_folder_is_one_line(library, tmp_path):
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "summary.json").write_text('{"renders": []}')
    result = extract_many(library, "--out", tmp_path / "out")
    assert result.returncode == 2
    assert result.stderr.strip() == (f"python -m addon extract-many: error: {tmp_path / 'out' / 'summary.json'} is "
                                     "not a summary of extract-many; pass --force to replace it or choose another "
                                     "--out")
    missing = extract_many(tmp_path / "nowhere", "--out", tmp_path / "other")
    assert missing.returncode == 2
    assert missing.stderr.strip() == f"python -m addon extract-many: error: {tmp_path / 'nowhere'}: no such folder"


def test_more_fitted_lights_than_the_fit_places_are_refused_up_front_not_probe_by_probe(library, tmp_path):
    result = extract_many(library, "--method", "fit", "-n", 65, "--out", tmp_path / "out")
    assert result.returncode == 2
    assert result.stderr.strip() == ("python -m addon extract-many: error: the fit method places at most 64 lights, "
                                     "got 65; use the variance cut for more")
    assert not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_is_one_line(library, tmp_path):
    pytest.importorskip("distributed")
    result = subprocess.run([sys.executable, "-m", "addon", "extract-many", str(library), "--out", str(tmp_path),
                             "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, timeout=120,
                            cwd=REPO, env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"})
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].startswith(
        "python -m addon extract-many: error: cannot reach the Dask scheduler at tcp://127.0.0.1:9 (")


def test_outputs_keep_the_suffix_only_where_two_probes_would_share_a_name():
    stems = output_stems(["a/sky.exr", "a/Sky.hdr", "a/sun.exr", "b/sky.exr", "summary.exr"])
    assert stems == {"a/sky.exr": "a/sky-exr", "a/Sky.hdr": "a/Sky-hdr", "a/sun.exr": "a/sun", "b/sky.exr": "b/sky",
                     "summary.exr": "summary-exr"}


def test_each_host_shares_its_cores_among_its_workers():
    from addon.cluster import thread_shares

    found = {f"tcp://{host}:{port}": {"host": host, "cores": cores}
             for host, cores, ports in (("a", 8, (1, 2, 3)), ("b", 2, (1, 2, 3)), ("c", 16, (1,)))
             for port in ports}
    assert thread_shares(found) == {"a": 2, "b": 1, "c": 16}
