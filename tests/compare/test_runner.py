"""The runner end to end on a tiny configuration: two small probes, 4 and 16 lamps, a few samples,
a few percent of the course scene's resolution; then resuming, a failing variant and the page."""

import json
import os
import re
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest

from addon.core.irradiance import ProbeIrradiance, irradiance_error
from addon.core.probe import prepare_radiance
from addon.core.probe_file import read_probe_pixels
from addon.core.light_list import light_set_from_document
from addon.core.spherical_harmonics import sh9_coefficients, sh9_irradiance_error
from addon.comparison.model import Variant, new_entry, output_stem, probe_labels, probe_names
from tests.exr_files import write_exr

from .conftest import BLENDERS_PYTHON_LACKS, COMPARE, REPO, SCENE, run_compare, run_without

COUNTS = [4, 16]
WORLD_SAMPLES = [4, 16, 64]
SPLITS = ["median-cut", "variance"]
TINY = ["--counts", *COUNTS, "--lamp-methods", *SPLITS, "--samples", 4, "--world-samples", *WORLD_SAMPLES, "--reference-samples", 256,
        "--resolution-percent", 10, "--scene", SCENE]


def load(out):
    with open(os.path.join(out, "results.json"), encoding="utf-8") as stream:
        return json.load(stream)


def identity(entry):
    return tuple(entry[name] for name in ("probe", "engine", "method", "split", "horizon_split", "shadow_softness",
                                          "angle_scale", "reflections", "count", "samples"))


def progress_lines(result):
    return [line for line in result.stderr.splitlines() if re.match(r"\[\d+/\d+\] ", line)]


@pytest.fixture(scope="module")
def first_run(small_probes, tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    result = run_compare("--hdri", *small_probes, "--out", out, *TINY)
    assert result.returncode == 0, result.stderr
    return out, result, load(out)


def blocked_light_lists(out, probes, probe, count):
    """Folders where ``probe``'s light lists of ``count`` hard-shadowed lamps go (one per split), so that
    those renders fail as no check before the run can foresee; their paths."""
    label = probe_labels(probes)[probe]
    paths = [os.path.join(out, output_stem(Variant(probe, "CYCLES", "lamps", count, 4, split, False, "hard", None,
                                                   "world"), label) + ".json") for split in SPLITS]
    for path in paths:
        os.makedirs(path)
    return paths


@pytest.fixture(scope="module")
def second_run(first_run, small_probes, tmp_path_factory):
    """The same command with a third probe whose 16-lamp renders fail: folders stand where their light lists go."""
    out, _, _ = first_run
    tiny_probe = write_exr(tmp_path_factory.mktemp("probe") / "tiny.exr", np.full((4, 8, 3), 0.5))
    blocked = blocked_light_lists(out, [*small_probes, tiny_probe], tiny_probe, 16)
    before = {name: os.path.getmtime(os.path.join(out, name))
              for name in (e["exr"] for e in load(out)["renders"])}
    result = run_compare("--hdri", *small_probes, tiny_probe, "--out", out, *TINY)
    return out, result, load(out), before, tiny_probe, blocked


def test_every_variant_is_rendered_timed_and_measured(first_run, small_probes):
    out, result, document = first_run
    assert document["scene"] == SCENE
    expected = {(p, "CYCLES", "reference", None, None, None, None, None, None, 256) for p in small_probes}
    expected |= {(p, "CYCLES", "world", None, None, None, None, None, None, s) for p in small_probes
                 for s in WORLD_SAMPLES}
    expected |= {(p, "CYCLES", "lamps", split, False, "hard", None, "world", n, 4) for p in small_probes
                 for split in SPLITS for n in COUNTS}
    renders = document["renders"]
    assert {identity(e) for e in renders} == expected
    assert len(progress_lines(result)) == len(expected)
    assert all("left)" in line for line in progress_lines(result))
    for entry in renders:
        assert entry["error"] is None
        assert entry["resolution"] == [60, 33]
        assert entry["render_seconds"] > 0
        for key in ("image", "exr"):
            assert not os.path.isabs(entry[key]) and os.path.isfile(os.path.join(out, entry[key]))
        if entry["method"] != "lamps":
            assert entry["irradiance_error"] is None
        if entry["method"] == "reference":
            assert entry["rmse"] is None and entry["error_image"] is None
        else:
            assert_metrics_of_the_files(out, entry, reference_of(renders, entry))
            assert os.path.isfile(os.path.join(out, entry["error_image"]))
    for entry in (e for e in renders if e["method"] == "lamps"):
        assert entry["setup_seconds"] > 0
        with open(os.path.join(out, entry["lights"]), encoding="utf-8") as stream:
            lights = json.load(stream)
        assert len(lights["lights"]) == entry["count"] and lights["method"] == entry["split"]
        assert entry["irradiance_error"] == lights["irradiance_error"]  # the operator's own estimate
        probe = ProbeIrradiance(prepare_radiance(read_probe_pixels(entry["probe"])))
        assert entry["irradiance_error"] == pytest.approx(irradiance_error(probe, light_set_from_document(lights)),
                                                          rel=1e-9)


def reference_of(renders, entry):
    return next(e for e in renders if e["probe"] == entry["probe"] and e["method"] == "reference")


def read_exr(out, entry):
    import OpenEXR

    with OpenEXR.File(os.path.join(out, entry["exr"])) as exr:
        return np.asarray(exr.channels()["RGB"].pixels, np.float64)


def assert_metrics_of_the_files(out, entry, reference_entry):
    """results.json's numbers are those of the EXRs beside it, by the definitions in
    addon/comparison/metrics.py's docstring, recomputed here."""
    image, reference = read_exr(out, entry), read_exr(out, reference_entry)
    squared = (image - reference) ** 2
    per_pixel = (squared / (reference ** 2 + 0.01 * reference.mean() ** 2)).mean(axis=2).ravel()
    worst_left_out = int(np.ceil(0.001 * per_pixel.size))
    assert entry["rmse"] == pytest.approx(np.sqrt(squared.mean()), rel=1e-9)
    assert entry["rel_mse"] == pytest.approx(per_pixel.mean(), rel=1e-9)
    assert entry["rel_mse_trimmed"] == pytest.approx(np.sort(per_pixel)[:-worst_left_out].mean(), rel=1e-9)
    bias = (image.mean(axis=(0, 1)) - reference.mean(axis=(0, 1))) / reference.mean(axis=(0, 1))
    np.testing.assert_allclose(entry["mean_bias"], bias, rtol=1e-9, atol=1e-12)


def test_the_exrs_are_linear_renders_of_the_scene(first_run):
    out, _, document = first_run
    import OpenEXR

    entry = document["renders"][0]
    with OpenEXR.File(os.path.join(out, entry["exr"])) as exr:
        pixels = exr.channels()["RGB"].pixels
    assert pixels.shape == (33, 60, 3) and pixels.dtype == np.float32
    assert 0.0 < pixels.mean() and pixels.max() < 1e3


def test_world_error_falls_as_its_samples_grow(first_run, small_probes):
    _, _, document = first_run
    for probe in small_probes:
        world = sorted((e for e in document["renders"] if e["probe"] == probe and e["method"] == "world"),
                       key=lambda e: e["samples"])
        assert [e["samples"] for e in world] == WORLD_SAMPLES
        for metric in ("rmse", "rel_mse"):
            values = [e[metric] for e in world]
            assert values == sorted(values, reverse=True), (probe, metric, values)


@pytest.mark.parametrize("split", SPLITS)
def test_more_lamps_bias_the_image_and_the_irradiance_less(first_run, small_probes, split):
    _, _, document = first_run
    for probe in small_probes:
        lamps = {e["count"]: e for e in document["renders"] if e["probe"] == probe and e["split"] == split}
        bias = {n: np.abs(e["mean_bias"]).max() for n, e in lamps.items()}
        assert bias[16] < bias[4], (probe, bias)
        assert lamps[16]["irradiance_error"]["rms"] < lamps[4]["irradiance_error"]["rms"], probe


def test_every_probe_has_one_exposure_and_its_region_overlays(first_run, small_probes):
    out, _, document = first_run
    assert [p["path"] for p in document["probes"]] == small_probes
    for probe in document["probes"]:
        assert probe["exposure"] > 0
        assert sorted(probe["overlays"]) == SPLITS
        radiance = prepare_radiance(read_probe_pixels(probe["path"]))  # the SH9 baseline of the probe's own pixels
        assert probe["sh9_irradiance_error"] == pytest.approx(
            sh9_irradiance_error(ProbeIrradiance(radiance), sh9_coefficients(radiance)), rel=1e-12)
        for overlays in probe["overlays"].values():
            assert sorted(overlays) == ["16", "4"]
            assert all(os.path.isfile(os.path.join(out, path)) for path in overlays.values())


def test_a_second_run_renders_only_what_is_missing_and_records_a_failure(second_run, first_run):
    out, result, document, before, tiny_probe, blocked = second_run
    assert result.returncode == 1, result.stderr
    assert "8 of 24 renders to make" in result.stderr
    assert all("tiny.exr" in line for line in progress_lines(result))
    for name, mtime in before.items():
        assert os.path.getmtime(os.path.join(out, name)) == mtime
    first = {identity(e): e["render_seconds"] for e in first_run[2]["renders"]}
    for entry in document["renders"]:
        if identity(entry) in first:
            assert entry["render_seconds"] == first[identity(entry)]
    tiny = {(e["split"], e["count"]): e for e in document["renders"] if e["probe"] == tiny_probe}
    for split, path in zip(SPLITS, blocked):
        failed = tiny[(split, 16)]
        assert failed["error"] == f"IsADirectoryError: [Errno 21] Is a directory: '{path}'"
        assert failed["exr"] is None and failed["rmse"] is None
        assert tiny[(split, 4)]["error"] is None and tiny[(split, 4)]["rmse"] is not None
    assert "2 render(s) failed" in result.stderr


def test_a_third_run_retries_only_the_failure(second_run, small_probes):
    out, _, _, _, tiny_probe, _ = second_run
    result = run_compare("--hdri", *small_probes, tiny_probe, "--out", out, *TINY)
    assert result.returncode == 1
    assert "2 of 24 renders to make" in result.stderr
    assert [line.split(":")[0] for line in progress_lines(result)] == [
        f"[{index}/2] tiny.exr Cycles {split}, hard, 16 lamps, 4 spp" for index, split in enumerate(SPLITS, 1)]


def test_other_settings_in_the_same_out_are_refused(first_run, small_probes):
    out, _, _ = first_run
    arguments = [a if a != 10 else 12 for a in TINY]
    result = run_compare("--hdri", *small_probes, "--out", out, *arguments, timeout=60)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert re.match(r"compare: error: .*results\.json holds renders made with other settings "
                    r"\(resolution \[60, 33\] here, \[72, 39\] asked\); pass --force", lines[-1])


CHECK = """<script>
window.addEventListener("load", () => {
  const images = [...document.images];
  const tables = [...document.querySelectorAll("table.results")];
  const report = {
    images: images.length,
    broken: images.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.getAttribute("src")),
    rows: tables.map(t => t.rows.length - 1),
    emptyCells: tables.flatMap(t => [...t.querySelectorAll("td")]).filter(c => !c.textContent.trim()).length,
    failures: [...document.querySelectorAll(".failed")].map(e => e.textContent),
    plots: document.querySelectorAll("svg polyline").length,
  };
  const out = document.createElement("pre");
  out.id = "check";
  out.textContent = JSON.stringify(report);
  document.body.appendChild(out);
});
</script>"""


def test_the_page_shows_every_image_table_and_failure_in_chromium(second_run, tmp_path):
    out, _, document, _, _, _ = second_run
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install chromium)")
        pytest.skip("chromium is not installed")
    with open(os.path.join(out, "index.html"), encoding="utf-8") as stream:
        page = stream.read()
    assert "http://" not in page.replace('xmlns="http://www.w3.org/2000/svg"', "") and "https://" not in page
    links = re.findall(r'href="([^"]+)"', page)
    assert len(links) == sum(bool(e["exr"]) + bool(e["lights"]) for e in document["renders"])
    assert all(os.path.isfile(os.path.join(out, link)) for link in links)
    checked = os.path.join(out, "check.html")  # beside index.html, so its relative image paths hold
    with open(checked, "w", encoding="utf-8") as stream:
        stream.write(page.replace("</body>", CHECK + "</body>"))
    try:
        result = subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path}",
             "--virtual-time-budget=10000", "--dump-dom", "file://" + checked],
            capture_output=True, text=True, timeout=120)
    finally:
        os.remove(checked)
    found = re.search(r'<pre id="check">(.*?)</pre>', result.stdout)
    assert found, result.stderr[-2000:]
    report = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    renders = document["renders"]
    expected_images = sum(bool(e["image"]) + bool(e["error_image"]) for e in renders)
    expected_images += sum(len(overlays) for p in document["probes"] for overlays in p["overlays"].values())
    assert report["broken"] == []
    assert report["images"] == expected_images
    assert report["rows"] == [sum(e["probe"] == p["path"] for e in renders) for p in document["probes"]]
    assert report["emptyCells"] == 0
    assert any("Is a directory" in text for text in report["failures"])
    # world and two kinds of lamps: whole and trimmed error against N and against time, render time against
    # N; the two kinds' irradiance error, RMS and max, against N, and the probe's SH9 level line
    assert all(p["sh9_irradiance_error"] for p in document["probes"])
    assert report["plots"] == (12 + 3 + 4 + 1) * len(document["probes"])


def test_an_unreadable_results_file_is_refused_not_overwritten(small_probes, tmp_path):
    (tmp_path / "results.json").write_text("{ half a file")
    result = run_compare("--hdri", *small_probes, "--out", tmp_path, *TINY, timeout=60)
    assert result.returncode == 2
    assert re.match(r"compare: error: cannot read .*results\.json .*; pass --force",
                    result.stderr.strip().splitlines()[-1])
    assert (tmp_path / "results.json").read_text() == "{ half a file"


def test_ctrl_c_stops_at_once_and_the_next_run_resumes(tmp_path):
    pytest.importorskip("bpy")
    probe = write_exr(tmp_path / "probe.exr", np.full((8, 16, 3), 0.5))
    out = tmp_path / "out"
    arguments = ["--hdri", probe, "--counts", 4, "--samples", 4, "--world-samples", 4, 16, 64,
                 "--reference-samples", 16, "--resolution-percent", 10, "--scene", SCENE, "--out", out]
    process = subprocess.Popen([sys.executable, COMPARE, *map(str, arguments)], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in process.stderr:
        if line.startswith("[1/5]"):
            process.send_signal(signal.SIGINT)
            break
    assert process.wait(timeout=60) == -signal.SIGINT
    process.stderr.close()
    done = len(load(out)["renders"])
    assert 1 <= done < 5
    (next((out / "renders").iterdir()) / ".rendering-1.exr").write_bytes(b"half a render")
    result = run_compare(*arguments)
    assert result.returncode == 0, result.stderr
    assert f"{5 - done} of 5 renders to make" in result.stderr
    assert not list(out.rglob(".rendering-*"))


def test_force_renders_everything_again_even_with_other_settings(tmp_path):
    pytest.importorskip("bpy")
    probe = write_exr(tmp_path / "probe.exr", np.full((8, 16, 3), 0.5))
    out = tmp_path / "out"
    arguments = ["--hdri", probe, "--counts", 4, "--samples", 2, "--world-samples", 2, "--reference-samples", 4,
                 "--scene", SCENE, "--out", out]
    assert run_compare(*arguments, "--resolution-percent", 5).returncode == 0
    result = run_compare(*arguments, "--resolution-percent", 4, "--force")
    assert result.returncode == 0, result.stderr
    assert "3 of 3 renders to make" in result.stderr
    document = load(out)
    assert document["settings"]["resolution"] == [24, 13]
    assert len(document["renders"]) == 3 and all(e["resolution"] == [24, 13] for e in document["renders"])


def test_shadow_variants_are_rows_of_their_own_and_resume(tmp_path):
    """hard and region at two angle scales: three lamp rows, each handed to the operator, named in the page,
    resumed one by one; and a results.json from before the variants (one --shadow-softness for the run)
    is taken over, not rendered again."""
    pytest.importorskip("bpy")
    sky = np.full((8, 16, 3), 0.2)
    sky[1, 5] = 400.0  # a sun, so that the shadows' softness shows
    probe = write_exr(tmp_path / "probe.exr", sky)
    out = tmp_path / "out"
    arguments = ["--hdri", probe, "--counts", 4, "--samples", 2, "--world-samples", 2, "--reference-samples", 4,
                 "--resolution-percent", 5, "--scene", SCENE, "--out", out]
    result = run_compare(*arguments, "--shadow-softness", "region", "hard", "--angle-scales", 0.5, 1)
    assert result.returncode == 0, result.stderr
    assert "5 of 5 renders to make" in result.stderr
    lamps = [e for e in load(out)["renders"] if e["method"] == "lamps"]
    assert [(e["shadow_softness"], e["angle_scale"]) for e in lamps] == [("hard", None), ("region", 1.0),
                                                                          ("region", 0.5)]
    import OpenEXR

    pixels = []
    for entry in lamps:
        with open(os.path.join(out, entry["lights"]), encoding="utf-8") as stream:
            lights = json.load(stream)
        assert lights["blender"]["shadow_softness"] == entry["shadow_softness"]
        if entry["angle_scale"] is not None:
            assert lights["blender"]["angle_scale"] == entry["angle_scale"]
        assert entry["irradiance_error"] == lights["irradiance_error"] == lamps[0]["irradiance_error"]
        with OpenEXR.File(os.path.join(out, entry["exr"])) as exr:
            pixels.append(exr.channels()["RGB"].pixels)
    assert not np.array_equal(pixels[0], pixels[1]) and not np.array_equal(pixels[1], pixels[2])
    with open(os.path.join(out, "index.html"), encoding="utf-8") as stream:
        page = stream.read()
    for label in ("Cycles median-cut, hard", "Cycles median-cut, region ×1", "Cycles median-cut, region ×0.5"):
        assert page.count(label) >= 2, label  # a row of the grid and of the table, and in the plots
    assert "Cycles median-cut, region ×0.5, 4 lamps, 2 spp" in page

    result = run_compare(*arguments, "--shadow-softness", "hard", "region", "--angle-scales", 0.25, 0.5)
    assert result.returncode == 0, result.stderr
    assert "1 of 5 renders to make" in result.stderr
    assert [line.split(":")[0] for line in progress_lines(result)] == [
        "[1/1] probe.exr Cycles median-cut, region ×0.25, 4 lamps, 2 spp"]
    assert len(load(out)["renders"]) == 6  # the ×1 row stays in the ledger and the page

    document = load(out)  # as the runner wrote it before shadows were variants, after a region run
    document["settings"].update(shadow_softness="REGION", engine="CYCLES", world_in_reflections=True)
    del document["settings"]["materials"]
    document["renders"] = [e for e in document["renders"] if e["method"] != "lamps" or e["angle_scale"] == 1.0]
    for entry in document["renders"]:
        for name in ("shadow_softness", "angle_scale", "irradiance_error", "engine", "horizon_split", "reflections",
                     "engine_settings"):
            del entry[name]
    (out / "results.json").write_text(json.dumps(document))
    result = run_compare(*arguments, "--shadow-softness", "region")
    assert result.returncode == 0, result.stderr
    assert "0 of 3 renders to make" in result.stderr
    region = [e for e in load(out)["renders"] if e["method"] == "lamps"]
    assert [(e["shadow_softness"], e["angle_scale"]) for e in region] == [("region", 1.0)]
    assert region[0]["irradiance_error"] == lamps[0]["irradiance_error"]


def test_labels_and_names_tell_probes_with_one_file_name_apart():
    probes = ["/x/a/probes/sky.hdr", "/x/b/probes/sky.hdr", "/x/world/forest.exr", "/z/p/sky.exr", "/z/p/sky.hdr",
              "/y/Sky/sun.exr", "/y/sky/sun.exr"]
    names = probe_names(probes)
    assert [names[p] for p in probes] == ["a/probes/sky.hdr", "b/probes/sky.hdr", "forest.exr", "sky.exr",
                                          "p/sky.hdr", "/y/Sky/sun.exr", "/y/sky/sun.exr"]
    labels = probe_labels(probes)
    assert [labels[p] for p in probes[:3]] == ["a-probes-sky", "b-probes-sky", "world-forest"]
    assert len({label.lower() for label in labels.values()}) == len(probes)  # apart on any file system
    assert all(re.fullmatch(r"[A-Za-z0-9_.][A-Za-z0-9_.-]*", label) for label in labels.values())


def test_a_render_that_two_probes_shared_is_made_again(tmp_path):
    pytest.importorskip("bpy")
    from addon.comparison.runner import Results

    shared = os.path.join("renders", "probes-sky", "reference-s0004.exr")
    os.makedirs(tmp_path / "renders" / "probes-sky")
    (tmp_path / shared).write_bytes(b"the second probe's render")
    probes = ["/a/probes/sky.exr", "/b/probes/sky.exr"]
    ledger = Results(str(tmp_path), {"scene": SCENE}, probes)
    ledger.document["renders"] = [
        {"probe": probe, "engine": "CYCLES", "method": "reference", "split": None, "horizon_split": None,
         "shadow_softness": None, "angle_scale": None, "reflections": None, "count": None, "samples": 4,
         "exr": shared, "error": None} for probe in probes]
    assert not any(ledger.done(Variant(probe, "CYCLES", "reference", None, 4), str(tmp_path)) for probe in probes)
    ledger.document["renders"].pop()
    assert ledger.done(Variant(probes[0], "CYCLES", "reference", None, 4), str(tmp_path))


def test_probes_with_one_file_name_keep_their_own_renders_and_rows(tmp_path):
    pytest.importorskip("bpy")
    dim, bright = (tmp_path / folder / "probes" for folder in ("a", "b"))
    paths = [write_exr(folder.mkdir(parents=True) or folder / "sky.exr", np.full((8, 16, 3), level))
             for folder, level in ((dim, 0.1), (bright, 0.8))]
    out = tmp_path / "out"
    result = run_compare("--hdri", *paths, "--counts", 4, "--samples", 2, "--world-samples", 2,
                         "--reference-samples", 4, "--resolution-percent", 5, "--scene", SCENE, "--out", out)
    assert result.returncode == 0, result.stderr
    lines = progress_lines(result)
    assert sum("a/probes/sky.exr" in line for line in lines) == sum("b/probes/sky.exr" in line for line in lines) == 3
    summary = [line.split()[0] for line in result.stderr.splitlines() if line.startswith(("a/", "b/"))]
    assert summary == ["a/probes/sky.exr"] * 2 + ["b/probes/sky.exr"] * 2  # world and lamps of each
    document = load(out)
    references = {e["probe"]: e["exr"] for e in document["renders"] if e["method"] == "reference"}
    assert len(set(references.values())) == 2
    import OpenEXR

    means = {}
    for probe, exr in references.items():
        with OpenEXR.File(str(out / exr)) as image:
            means[probe] = float(np.mean(image.channels()["RGB"].pixels))
    assert means[paths[1]] > 4 * means[paths[0]]  # each row measures its own probe
    page = (out / "index.html").read_text()
    assert ">a/probes/sky.exr</h2>" in page and ">b/probes/sky.exr</h2>" in page


@pytest.mark.parametrize("content", ["[1, 2]", '"results"', "null", '{"settings": []}', '{"renders": 3}',
                                     '{"settings": {}, "renders": [{"probe": "x"}]}', '{"name": "another tool"}'])
def test_a_results_file_that_is_not_ours_is_refused_not_overwritten(tmp_path, content):
    pytest.importorskip("bpy")
    from addon.comparison.runner import Results
    from addon.ledger import LedgerError

    (tmp_path / "results.json").write_text(content)
    with pytest.raises(LedgerError, match=r"results\.json is not a results\.json of this tool; pass --force"):
        Results(str(tmp_path), {"scene": SCENE}, []).load(force=False)
    assert (tmp_path / "results.json").read_text() == content


def test_the_runner_refuses_a_foreign_results_file_in_one_line(small_probes, tmp_path):
    (tmp_path / "results.json").write_text("[]")
    result = run_compare("--hdri", *small_probes, "--out", tmp_path, *TINY, timeout=60)
    assert result.returncode == 2
    assert re.fullmatch(r"compare: error: .*results\.json is not a results\.json of this tool; pass --force to "
                        r"replace it or choose another --out", result.stderr.strip().splitlines()[-1])
    assert (tmp_path / "results.json").read_text() == "[]"


def test_a_second_run_on_one_out_is_refused_naming_the_first(small_probes, tmp_path):
    from addon.ledger import FolderLock

    (tmp_path / "results.json").write_text('{"settings": {}, "renders": []}')
    with FolderLock(tmp_path):  # this test process stands for the first run
        result = run_compare("--hdri", *small_probes, "--out", tmp_path, *TINY, timeout=60)
    assert result.returncode == 2
    assert re.fullmatch(rf"compare: error: {re.escape(str(tmp_path))} is in use by another comparison run "
                        rf"\(process {os.getpid()} on .*\); wait for it to finish or choose another --out",
                        result.stderr.strip().splitlines()[-1])
    assert sorted(os.listdir(tmp_path)) == ["results.json"]


def test_only_bpy_and_numpy_are_needed_and_the_page_names_what_was_left_out(tmp_path):
    """As in Blender's own Python, which has none of the optional packages: the default probes (Blender's bundled
    EXRs) and the renders are read by Blender's loader, the overlays drawn, every measure but HDR-FLIP made, and
    the page says why HDR-FLIP is not."""
    pytest.importorskip("bpy")
    out = tmp_path / "out"
    result = run_without(BLENDERS_PYTHON_LACKS, COMPARE, "--counts", 4, "--samples", 2, "--world-samples", 2,
                         "--reference-samples", 4, "--resolution-percent", 5, "--scene", SCENE, "--out", out)
    assert result.returncode == 0, result.stderr
    document = load(out)
    assert [os.path.basename(probe["path"]) for probe in document["probes"]] == ["forest.exr", "sunset.exr"]
    assert len(document["renders"]) == 6
    for entry in document["renders"]:
        assert entry["error"] is None and entry["flip"] is None and os.path.isfile(out / entry["image"])
        if entry["method"] != "reference":
            assert_metrics_of_the_files(out, entry, reference_of(document["renders"], entry))
    for probe in document["probes"]:
        assert [os.path.isfile(out / path) for path in probe["overlays"]["median-cut"].values()] == [True]
    left_out = "HDR-FLIP left out: flip-evaluator is not installed"
    assert document["left_out"] == [left_out] and left_out in result.stderr.splitlines()
    assert f'<p class="note">{left_out}</p>' in (out / "index.html").read_text(encoding="utf-8")


def test_a_measure_left_out_is_named_once_with_the_probes_it_concerns():
    pytest.importorskip("bpy")
    from addon.comparison.runner import left_out

    missing = [{"name": name, "flip_left_out": "flip-evaluator is not installed"} for name in ("a.exr", "b.exr")]
    assert left_out(missing) == ["HDR-FLIP left out: flip-evaluator is not installed"]
    dark = [{"name": "a.exr", "flip_left_out": None}, {"name": "b.exr", "flip_left_out": "the reference is black"},
            {"name": "c.exr", "flip_left_out": "the reference is black"}]
    assert left_out(dark) == ["HDR-FLIP left out for b.exr, c.exr: the reference is black"]
    assert left_out(dark[:1]) == []


def test_a_render_with_nan_pixels_is_a_failure_not_a_nan_in_results_json(tmp_path):
    pytest.importorskip("bpy")
    import io

    from addon.comparison.runner import finish_probe

    probe = write_exr(tmp_path / "probe.exr", np.full((8, 16, 3), 0.5))
    (tmp_path / "renders").mkdir()
    render = np.full((4, 8, 3), 0.5)
    entries = []
    for method, samples in (("reference", 16), ("world", 4)):
        write_exr(tmp_path / "renders" / f"{method}.exr", render)
        entries.append({**new_entry(Variant(probe, "CYCLES", method, None, samples), [8, 4]), "exr": f"renders/{method}.exr"})
        render = render.copy()
        render[1, 2, 0] = np.nan
    finish_probe(probe, entries, str(tmp_path), io.StringIO(), "probe", "probe.exr")
    assert entries[0]["error"] is None and entries[0]["image"] == "renders/reference.png"
    assert entries[1]["error"] == "the render holds NaN or infinite pixels" and entries[1]["rel_mse"] is None
    json.dumps(entries, allow_nan=False)


def test_eevee_is_a_row_group_of_its_own_measured_against_the_cycles_reference(tmp_path):
    """--engines CYCLES EEVEE: one Cycles reference; EEVEE's world-lit render and its lamps are rows of an
    EEVEE group in the page, and results.json records the EEVEE settings each render had."""
    pytest.importorskip("bpy")
    sky = np.full((8, 16, 3), 0.2)
    sky[1, 5] = 400.0
    probe = write_exr(tmp_path / "probe.exr", sky)
    out = tmp_path / "out"
    result = run_compare("--hdri", probe, "--engines", "CYCLES", "EEVEE", "--counts", 4, "--samples", 1,
                         "--world-samples", 2, "--reference-samples", 4, "--resolution-percent", 5, "--scene", SCENE,
                         "--out", out, timeout=600)
    assert result.returncode == 0, result.stderr
    renders = load(out)["renders"]
    assert [(e["engine"], e["method"]) for e in renders] == [
        ("CYCLES", "reference"), ("CYCLES", "world"), ("CYCLES", "lamps"), ("EEVEE", "world"), ("EEVEE", "lamps")]
    eevee = {e["method"]: e for e in renders if e["engine"] == "EEVEE"}
    for entry in eevee.values():
        assert entry["engine_settings"]["samples"] == 1 and entry["rel_mse"] is not None
        assert entry["engine_settings"]["engine_id"].startswith("BLENDER_EEVEE")
    assert eevee["world"]["engine_settings"]["sun_threshold"] > 0  # EEVEE's own world lighting, sun extraction on
    lamps = eevee["lamps"]["engine_settings"]
    assert lamps["sun_threshold"] == 0 and lamps["shadowed_lamps"] == lamps["lamps"] == 4
    assert lamps["shadow_pool_size"] == "512" and lamps["shadow_resolution_scale"] == pytest.approx(1.0)
    page = (out / "index.html").read_text(encoding="utf-8")
    assert re.search(r'<th class="text group" colspan="\d+">EEVEE</th>', page)
    for label in ("EEVEE world HDRI", "EEVEE median-cut, hard", "Cycles median-cut, hard"):
        assert page.count(label) >= 2, label
