import copy
import datetime
import html
import json
import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser

import pytest

from addon.comparison.model import Variant, new_entry, output_stem
from addon.comparison.report import (PAGE, irradiance_series, log_ticks, page, plot, row_colors, row_name, rows_of,
                                     write_page)
from tests.conftest import REPO

HOSTILE = """<script>document.title = "pwned & 'owned'"</script>"""  # would retitle the page if it ran
HOSTILE_FILE_NAME = """<img src=x onerror="document.title = 'pwned & owned'">.blend"""  # no slash: a basename
HOSTILE_LABEL = 'sky" onclick="document.title = 1'
HOSTILE_IMAGE = 'renders/a "b" & <c>.png'


def test_log_ticks_cover_the_range_with_round_numbers():
    assert log_ticks(0.9, 1100) == [1, 10, 100, 1000]
    assert log_ticks(0.025, 0.2) == [0.03, 0.05, 0.1, 0.2]


def test_plot_draws_one_line_per_series_and_skips_values_a_log_axis_cannot_show():
    svg = plot([("world HDRI", "#00f", False, [(4, 0.5), (16, 0.1), (64, 0.0)]),
                ("median-cut lamps", "#f00", True, [(4, 0.3), (16, 0.05)])], "N", "relative MSE", "title",
               x_ticks_at_data=True)
    assert svg.startswith("<svg") and svg.endswith("</svg>")
    assert len(re.findall("<polyline", svg)) == 2
    assert len(re.findall("<circle", svg)) == 4  # the zero is left out
    assert ">16<" in svg and "world HDRI" in svg


def test_plot_without_data_says_so():
    assert "No relative MSE" in plot([], "N", "relative MSE", "title")


def lamp_entry(split, softness, scale, count, rms, engine="CYCLES", horizon=False, reflections="world"):
    return {"engine": engine, "method": "lamps", "split": split, "horizon_split": horizon, "shadow_softness": softness,
            "angle_scale": scale, "reflections": reflections, "count": count, "samples": 16,
            "irradiance_error": {"rms": rms, "max": 2 * rms}}


def world_entry(engine, samples):
    return {"engine": engine, "method": "world", "split": None, "horizon_split": None, "shadow_softness": None,
            "angle_scale": None, "reflections": None, "count": None, "samples": samples}


def test_rows_are_grouped_by_engine_and_ordered_by_placement_then_shadows():
    entries = [lamp_entry("variance", "hard", None, 4, 0.1), lamp_entry("median-cut", "region", 0.5, 4, 0.2),
               lamp_entry("median-cut", "spread", 1.0, 4, 0.2), lamp_entry("median-cut", "hard", None, 4, 0.2),
               lamp_entry("median-cut", "hard", None, 4, 0.2, reflections="lamps"),
               lamp_entry("median-cut", "hard", None, 4, 0.2, horizon=True),
               lamp_entry("median-cut", "region", 1.0, 4, 0.2, engine="EEVEE"), world_entry("EEVEE", 16),
               world_entry("CYCLES", 4)]
    assert [row_name(row) for row in rows_of(entries)] == [
        "Cycles world HDRI", "Cycles median-cut, hard", "Cycles median-cut, hard, lamps only",
        "Cycles median-cut, region ×0.5", "Cycles median-cut, spread ×1", "Cycles median-cut, horizon, hard",
        "Cycles variance, hard", "EEVEE world HDRI", "EEVEE median-cut, region ×1"]
    assert len(set(row_colors(entries).values())) == 9


def test_the_irradiance_plot_has_one_rms_and_one_max_line_per_way_of_placing_the_lamps():
    entries = [lamp_entry("median-cut", softness, scale, count, rms, engine)
               for softness, scale in (("hard", None), ("region", 0.5)) for count, rms in ((4, 0.3), (16, 0.1))
               for engine in ("CYCLES", "EEVEE")]
    entries.append(lamp_entry("median-cut", "hard", None, 16, 0.02, horizon=True))
    entries.append(lamp_entry("variance", "hard", None, 16, 0.05) | {"irradiance_error": None})  # an old light list
    series = irradiance_series(entries, row_colors(entries))
    assert [(name, dashed, points) for name, _, dashed, points in series] == [
        ("median-cut RMS", False, [(4, 0.3), (16, 0.1)]), ("median-cut max", True, [(4, 0.6), (16, 0.2)]),
        ("median-cut, horizon RMS", False, [(16, 0.02)]), ("median-cut, horizon max", True, [(16, 0.04)])]
    with_sh9 = irradiance_series(entries, row_colors(entries), {"rms": 0.042, "max": 0.1})
    assert with_sh9[:-1] == series
    assert with_sh9[-1][0] == "SH9 RMS (9 coefficients)" and with_sh9[-1][3] == [(4, 0.042), (16, 0.042)]


def measured(variant, rel_mse, label="sky"):
    """A results.json entry of a render that succeeded, with its files and errors."""
    stem = output_stem(variant, label)
    lamps, reference = variant.method == "lamps", variant.method == "reference"
    return new_entry(variant, [60, 33]) | {
        "render_seconds": 2.0 * (variant.count or variant.samples), "setup_seconds": 0.02 if lamps else None,
        "image": stem + ".png", "exr": stem + ".exr", "error_image": None if reference else stem + "-error.png",
        "lights": stem + ".json" if lamps else None, "rmse": None if reference else rel_mse / 3,
        "rel_mse": None if reference else rel_mse, "rel_mse_trimmed": None if reference else rel_mse / 2,
        "mean_bias": None if reference else [0.01, -0.02, 0.03],
        "irradiance_error": {"rms": rel_mse / 4, "max": rel_mse / 2} if lamps else None}


def results_document(probe="/probes/sky.exr", name="sky.exr", label="sky", scene="/scenes/course.blend",
                     machine="a-machine", error="light count must be between 1 and 8", overlay_error=None,
                     image=None):
    """A results.json document as the runner writes it: one probe rendered by both engines, two ways of
    placing the lamps (one cut at the horizon first), one failed render; in the grid's order."""
    lamps = {"probe": probe, "engine": "CYCLES", "method": "lamps", "samples": 4, "reflections": "world"}
    hard = {**lamps, "split": "median-cut", "horizon_split": False, "shadow_softness": "hard"}
    renders = [measured(Variant(probe, "CYCLES", "reference", None, 64), None, label),
               measured(Variant(probe, "CYCLES", "world", None, 4), 0.4, label),
               measured(Variant(probe, "CYCLES", "world", None, 16), 0.1, label),
               measured(Variant(**hard, count=4), 0.3, label), measured(Variant(**hard, count=16), 0.05, label),
               measured(Variant(**lamps, count=4, split="variance", horizon_split=True, shadow_softness="region",
                                angle_scale=0.5), 0.2, label),
               measured(Variant(probe, "EEVEE", "world", None, 4), 0.6, label),
               new_entry(Variant(**hard, count=32), [60, 33]) | {"error": error}]
    if image is not None:
        renders[1]["image"] = image
    overlays = {"variance+horizon": {"4": f"probes/{label}-variance+horizon-n004.png"},
                "median-cut": {"16": f"probes/{label}-median-cut-n016.png", "4": f"probes/{label}-median-cut-n004.png"}}
    summary = {"path": probe, "label": label, "name": name, "exposure": 1.25, "width": 256, "height": 128,
               "overlays": overlays, "reference": renders[0]["image"]}
    if overlay_error is not None:
        summary["overlay_error"] = overlay_error
    settings = {"scene": scene, "resolution": [60, 33], "rotation": [0.0, 0.0, 90.0], "blender": "4.5.0",
                "cpu_count": 16, "machine": machine, "engines": ["CYCLES", "EEVEE"], "materials": "diffuse"}
    return {"scene": scene, "settings": settings, "probes": [summary], "renders": renders, "date": "1999-01-02 03:04"}


def hostile_document():
    """Every text of the document that reaches the page, as markup that would run if it went in raw."""
    document = results_document(probe=f"/probes/{HOSTILE}/sky.exr", name=f"{HOSTILE}.exr", label=HOSTILE_LABEL,
                                scene=f"/scenes/{HOSTILE_FILE_NAME}", machine=HOSTILE,
                                error=f"cannot read {HOSTILE}", overlay_error=HOSTILE, image=HOSTILE_IMAGE)
    document["left_out"] = [f"HDR-FLIP left out for {HOSTILE}.exr: the reference is black"]
    return document


class Elements(HTMLParser):
    """Every element of a page as (tag, attributes, the text inside it), a <br> read as a line break."""

    VOID = {"img", "meta", "br"}

    def __init__(self, text):
        super().__init__(convert_charrefs=True)
        self.elements, self.open = [], []
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attributes):
        element = (tag, dict(attributes), [])
        self.elements.append(element)
        if tag == "br":
            self.handle_data("\n")
        elif tag not in self.VOID:
            self.open.append(element)

    def handle_startendtag(self, tag, attributes):
        self.elements.append((tag, dict(attributes), []))

    def handle_endtag(self, tag):
        while self.open and self.open.pop()[0] != tag:
            pass

    def handle_data(self, data):
        for _, _, text in self.open:
            text.append(data)

    def texts(self, tag, class_name=None):
        """The text of every ``tag`` element (of that class), whitespace runs as one space."""
        return [" ".join("".join(text).split()) for name, attributes, text in self.elements
                if name == tag and (class_name is None or attributes.get("class") == class_name)]

    def attributes(self, tag, attribute):
        return [attributes[attribute] for name, attributes, _ in self.elements
                if name == tag and attribute in attributes]


def test_the_page_shows_the_document_s_probe_renders_tables_and_plots():
    document = results_document()
    elements = Elements(page(document))
    assert elements.texts("title")[0] == "Median Cut Lights: world HDRI against lamp constellations"
    assert ("Scene course.blend, every material a grey diffuse one, rendered with Cycles and EEVEE, 60×33 pixels, "
            "probe rotation 0 0 90°, Blender 4.5.0, 16 CPU threads (a-machine); run of 1999-01-02 03:04.") \
        in elements.texts("p", "note")[0]
    assert elements.texts("p", "failed") == ["1 render(s) failed: see the tables below."]
    assert elements.texts("h2") == ["sky.exr"] and elements.attributes("h2", "id") == ["sky"]
    assert elements.texts("p", "note")[2] == ("/probes/sky.exr, 256×128; all pictures of this probe share one "
                                              "exposure (×1.25).")
    assert elements.texts("h3") == ["Reading the error images", "Median Cut regions and lamp positions",
                                    "Variance regions cut at the horizon first and lamp positions",
                                    "Renders and their error against the reference", "Times and errors"]
    overlays = ["probes/sky-median-cut-n004.png", "probes/sky-median-cut-n016.png",
                "probes/sky-variance+horizon-n004.png"]
    renders = document["renders"]
    assert elements.attributes("img", "src") == overlays + [
        path for e in renders for path in (e["image"], e["error_image"]) if path]
    assert elements.attributes("a", "href") == [path for e in renders for path in (e["exr"], e["lights"]) if path]
    assert elements.texts("th", "text group") == ["Cycles", "EEVEE"]
    assert elements.texts("th", "text") == [
        "method", "reference Cycles, 64 spp", "Cycles world HDRI", "Cycles median-cut, hard 4 spp",
        "Cycles variance, horizon, region ×0.5 4 spp", "EEVEE world HDRI 4 samples", "method", "status"]
    assert elements.texts("th")[1:4] == ["N = 4", "N = 16", "N = 32"]
    results = elements.texts("td", "text")
    assert results[::2] == ["reference", "Cycles world HDRI", "Cycles world HDRI", "Cycles median-cut, hard",
                            "Cycles median-cut, hard", "Cycles median-cut, hard",
                            "Cycles variance, horizon, region ×0.5", "EEVEE world HDRI"]
    assert results[1::2] == ["ok"] * 5 + ["light count must be between 1 and 8"] + ["ok"] * 2
    assert elements.texts("span", "failed") == ["failed: light count must be between 1 and 8",
                                                "light count must be between 1 and 8"]  # the grid's, the table's
    assert "Cycles median-cut, hard, 16 lamps, 4 spp, 32.0 s, relMSE 0.05 · EXR · light list" \
        in elements.texts("figcaption")
    assert elements.attributes("svg", "aria-label") == [
        "relative MSE against N (samples per pixel or lamps)", "relative MSE against render time (s)",
        "render time (s) against N (samples per pixel or lamps)", "irradiance error against N (lamps)"]
    assert elements.texts("text")[:4] == ["0.1%", "1%", "10%", "100%"]  # the error images' colour scale
    # four measured rows, whole and trimmed, against N and against time; their times; RMS and max of two placings
    assert len(elements.attributes("polyline", "points")) == 4 * 2 * 2 + 4 + 2 * 2


def test_the_page_says_which_measures_were_left_out_and_why():
    document = results_document()
    assert Elements(page(document)).texts("p", "note")[1].startswith("Each error image shows")
    document["left_out"] = ["HDR-FLIP left out: flip-evaluator is not installed",
                            "HDR-FLIP left out for sky.exr: the reference is black"]
    assert Elements(page(document)).texts("p", "note")[1:3] == document["left_out"]


def test_the_same_document_gives_the_same_page_bytes_whatever_the_order_of_its_keys(tmp_path):
    document = results_document()

    def reordered(value):
        if isinstance(value, dict):
            return {key: reordered(value[key]) for key in reversed(list(value))}
        return [reordered(item) for item in value] if isinstance(value, list) else value

    for folder, written in (("first", document), ("second", copy.deepcopy(document)),
                            ("reordered", json.loads(json.dumps(reordered(document))))):
        os.mkdir(tmp_path / folder)
        write_page(str(tmp_path / folder), written)
    first = (tmp_path / "first" / PAGE).read_bytes()
    assert b"Cycles variance, horizon, region" in first
    assert (tmp_path / "second" / PAGE).read_bytes() == first
    assert (tmp_path / "reordered" / PAGE).read_bytes() == first


def test_the_page_does_not_depend_on_the_hash_seed(tmp_path):
    """Sets of strings iterate in a per-process order: the page must sort whatever it takes from one."""
    (tmp_path / "results.json").write_text(json.dumps(results_document()))
    script = ("import json, sys; from addon.comparison.report import page; "
              "sys.stdout.write(page(json.load(open(sys.argv[1]))))")
    pages = {subprocess.run([sys.executable, "-c", script, str(tmp_path / "results.json")], cwd=REPO, check=True,
                            capture_output=True, env={**os.environ, "PYTHONHASHSEED": seed}).stdout
             for seed in ("1", "2", "3")}
    assert len(pages) == 1 and b"Variance regions cut at the horizon first" in pages.pop()


def test_the_page_gives_the_run_s_date_not_today_s():
    document = results_document()
    shown = page(document)
    assert "run of 1999-01-02 03:04." in shown
    assert datetime.date.today().isoformat() not in shown and str(datetime.date.today().year) not in shown
    del document["date"]
    assert "run of an unknown date." in page(document)


def test_every_text_of_the_document_goes_into_the_page_as_text_never_as_markup():
    shown = page(hostile_document())
    assert HOSTILE not in shown and HOSTILE_FILE_NAME not in shown and HOSTILE_LABEL not in shown
    assert HOSTILE_IMAGE not in shown
    elements = Elements(shown)
    tags = {name for name, _, _ in elements.elements}
    assert "script" not in tags and {"h2", "table", "svg", "polyline"} <= tags
    assert not [name for _, attributes, _ in elements.elements for name in attributes if name.startswith("on")]
    assert "x" not in elements.attributes("img", "src")
    notes = elements.texts("p", "note")
    assert f"Scene {HOSTILE_FILE_NAME}, every material" in notes[0] and f"({HOSTILE}); run of" in notes[0]
    assert notes[1] == f"HDR-FLIP left out for {HOSTILE}.exr: the reference is black"
    assert elements.texts("h2") == [f"{HOSTILE}.exr"] and elements.attributes("h2", "id") == [HOSTILE_LABEL]
    assert notes[3].startswith(f"/probes/{HOSTILE}/sky.exr, 256×128;")
    assert elements.texts("p", "failed") == ["1 render(s) failed: see the tables below.",
                                             f"No region overlay: {HOSTILE}"]
    assert elements.texts("span", "failed") == [f"failed: cannot read {HOSTILE}", f"cannot read {HOSTILE}"]
    assert HOSTILE_IMAGE in elements.attributes("img", "src")
    assert f"{HOSTILE}.exr: error against N" in elements.texts("text")
    for text in (HOSTILE, HOSTILE_FILE_NAME, HOSTILE_LABEL):
        shown = shown.replace(html.escape(text), "")
    assert "document.title" not in shown  # where the hostile texts show, they show escaped


def test_a_browser_shows_the_hostile_texts_and_runs_none_of_them(tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed (apt-get install chromium)")
        pytest.skip("chromium is not installed")
    write_page(str(tmp_path), hostile_document())
    result = subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", f"--user-data-dir={tmp_path / 'profile'}",
         "--virtual-time-budget=5000", "--dump-dom", (tmp_path / PAGE).as_uri()],
        capture_output=True, text=True, timeout=120)
    elements = Elements(result.stdout)
    assert elements.texts("title")[0] == "Median Cut Lights: world HDRI against lamp constellations", result.stderr
    assert elements.texts("h2") == [f"{HOSTILE}.exr"]
    assert "script" not in {name for name, _, _ in elements.elements}
