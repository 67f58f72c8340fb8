"""index.html: the comparison as one page that needs no network and no script.

Pictures are the PNGs next to it in --out (referenced by relative path, so the folder is the
unit to copy); plots are inline SVG drawn here, so the page depends on nothing but a browser.

All the markup is in report.html beside this file: the page, then the fragments it is built of,
filled in by string.Template (Blender's Python has no template library). Every value is escaped
on its way into a template, by ``escaped`` alone; only what a template produced (Markup) goes in
as it is.
"""

import functools
import html
import math
import os
import re
from string import Template

from ..core.extract import METHODS
from ..core.output_file import write_bytes_atomically
from .imaging import ERROR_DECADES, VIRIDIS
from .model import ENGINES, n_of, regions_key, regions_order, render_name, row_name, row_of, row_order, rows_of

PAGE = "index.html"
TEMPLATES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "report.html")
FRAGMENT = re.compile(r"^<!-- fragment: ([a-z_]+) -->\n", re.MULTILINE)
WORLD_COLORS = {"CYCLES": "#1f77b4", "EEVEE": "#17becf"}
LAMP_COLORS = ("#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#7f7f7f", "#aec7e8")
SH9_COLOR = "#000000"  # the SH9 baseline's level line in the irradiance plot
NO_VALUE = "–"  # an en dash: a table cell with nothing to show, or the reference's N


class Markup(str):
    """HTML that a template here produced: it goes into another template as it is."""


def escaped(value):
    """The page's one escape: any value as HTML text (quotes too, for attributes), Markup as it is."""
    return value if isinstance(value, Markup) else Markup(html.escape(str(value), quote=True))


@functools.cache
def templates():
    """{name: Template} of report.html: the page, then each fragment after its ``<!-- fragment: name -->``
    line. Read on first use, so that importing this module needs no file."""
    with open(TEMPLATES, encoding="utf-8") as stream:
        text = stream.read()
    parts = FRAGMENT.split(text)
    return {"page": Template(parts[0]), **{name: Template(body.removesuffix("\n"))
                                           for name, body in zip(parts[1::2], parts[2::2])}}


def render(template, **values):
    """The template named ``template`` filled in, every value escaped (see escaped): only Markup can add
    markup."""
    return Markup(templates()[template].substitute({name: escaped(value) for name, value in values.items()}))


def joined(fragments, separator=""):
    """Fragments one after the other, each (and the separator) escaped like any value."""
    return Markup(escaped(separator).join(escaped(fragment) for fragment in fragments))


def write_page(out, document):
    """Write ``out``/index.html for a results.json document (atomically, like every output)."""
    write_bytes_atomically(os.path.join(out, PAGE), page(document).encode("utf-8"))


def page(document):
    """The page of a results.json document: the same document, the same page (its date is the run's)."""
    settings = document["settings"]
    renders = document["renders"]
    width, height = settings["resolution"]
    failed = sum(1 for e in renders if e["error"])
    colors = row_colors(renders)
    sections = [probe_section(probe, [e for e in renders if e["probe"] == probe["path"]], colors)
                for probe in document["probes"]]
    return render(
        "page", scene=os.path.basename(document["scene"]),
        materials=", every material a grey diffuse one" if settings.get("materials") == "diffuse" else "",
        engines=" and ".join(ENGINES[e] for e in settings.get("engines", ["CYCLES"])), width=width, height=height,
        rotation=" ".join(f"{angle:g}" for angle in settings["rotation"]), blender=settings["blender"],
        cpu_count=settings["cpu_count"], machine=settings["machine"], date=document.get("date", "an unknown date"),
        failures=render("failed_paragraph", text=f"{failed} render(s) failed: see the tables below.") if failed else "",
        left_out=joined((render("note", text=line) for line in document.get("left_out", [])), "\n"),
        **error_scale(), probes=joined(sections, "\n"))


def probe_section(probe, entries, colors):
    name = probe.get("name") or os.path.basename(probe["path"])  # as much of the path as tells probes apart
    overlays = []
    for regions, figures in sorted(probe["overlays"].items(), key=lambda item: regions_order(item[0])):
        split, _, horizon = regions.partition("+")
        overlays.append(render(
            "overlays", method=METHODS[split].label, horizon=" cut at the horizon first" if horizon else "",
            figures=joined((render("overlay_figure", path=path, regions=regions, count=count)
                            for count, path in sorted(figures.items(), key=lambda item: int(item[0]))), "\n")))
    overlay_error = probe.get("overlay_error")
    plots = [plot(series_of(entries, "n", colors), "N (samples per pixel or lamps)", "relative MSE",
                  f"{name}: error against N", x_ticks_at_data=True),
             plot(series_of(entries, "seconds", colors), "render time (s)", "relative MSE",
                  f"{name}: error against render time"),
             plot(time_series(entries, colors), "N (samples per pixel or lamps)", "render time (s)",
                  f"{name}: time per frame against N", x_ticks_at_data=True),
             plot(irradiance_series(entries, colors, probe.get("sh9_irradiance_error")), "N (lamps)",
                  "irradiance error", f"{name}: irradiance error against N", x_ticks_at_data=True)]
    return render(
        "probe_section", label=probe["label"], name=name, path=probe["path"],
        size=render("probe_size", width=probe["width"], height=probe["height"]) if "width" in probe else "",
        exposure=f"{probe['exposure']:.4g}", overlays=joined(overlays),
        overlay_error=render("failed_paragraph", text=f"No region overlay: {overlay_error}") if overlay_error else "",
        grid=image_grid(entries), table=results_table(entries), plots=joined(plots, "\n"))


def row_colors(entries):
    """{row: colour}, one colour per row across the whole page, so that every probe's plots agree."""
    rows = rows_of(entries)
    colors = {row: WORLD_COLORS[row[0]] for row in rows if row[1:] == ("world",)}
    lamp_rows = [row for row in rows if len(row) > 2]
    return {**colors, **{row: LAMP_COLORS[i % len(LAMP_COLORS)] for i, row in enumerate(lamp_rows)}}


def engine_groups(entries):
    """[(engine, its rows)] in page order, the reference left out."""
    rows = [row for row in rows_of(entries) if row != ("reference",)]
    return [(engine, [row for row in rows if row[0] == engine]) for engine in ENGINES
            if any(row[0] == engine for row in rows)]


def image_grid(entries):
    columns = sorted({n_of(e) for e in entries if e["method"] != "reference"})
    span = max(len(columns), 1) + 1
    rows = [render("grid_reference_row", samples=entry["samples"], span=span - 1, cell=cell(entry))
            for entry in entries if entry["method"] == "reference"]
    for engine, engine_rows in engine_groups(entries):
        rows.append(render("grid_engine_row", span=span, engine=ENGINES[engine]))
        for row in engine_rows:
            by_n = {n_of(e): e for e in entries if row_of(e) == row}
            samples = next(iter(by_n.values()))["samples"]
            shown_samples = "" if row[1:] == ("world",) and engine == "CYCLES" else render(
                "grid_samples", samples=samples, unit="spp" if engine == "CYCLES" else "samples")
            cells = joined(render("data_cell", content=cell(by_n[n]) if n in by_n else "") for n in columns)
            rows.append(render("grid_row", name=row_name(row), samples=shown_samples, cells=cells))
    return render("grid", columns=joined(render("header_cell", text=f"N = {n}") for n in columns),
                  rows=joined(rows, "\n"))


def cell(entry):
    if entry["error"]:
        return render("failed", text=f"failed: {entry['error']}")
    caption = f"{render_name(entry)}, {entry['render_seconds']:.1f} s"
    if entry["rel_mse"] is not None:
        caption += f", relMSE {entry['rel_mse']:.3g}"
    return render("render_figure", image=entry["image"], caption=caption, exr=entry["exr"],
                  error_image=render("error_image", path=entry["error_image"], caption=caption)
                  if entry["error_image"] else "",
                  light_list=render("light_list_link", path=entry["lights"]) if entry.get("lights") else "")


def results_table(entries):
    flip = any(e.get("flip") is not None for e in entries)  # only where flip-evaluator is installed
    headers = ["N", "spp", "render s", "lamps s", "RMSE", "relative MSE", "relative MSE, best 99.9 %"]
    headers += ["HDR-FLIP"] * flip + ["bias R", "bias G", "bias B", "irradiance error RMS", "irradiance error max"]
    rows = []
    for e in sorted(entries, key=lambda e: (row_order(row_of(e)), n_of(e))):
        values = [n_of(e) if e["method"] != "reference" else NO_VALUE, e["samples"],
                  number(e["render_seconds"], ".2f"), number(e["setup_seconds"], ".3f"), number(e["rmse"], ".4g"),
                  number(e["rel_mse"], ".4g"), number(e["rel_mse_trimmed"], ".4g")]
        values += [number(e.get("flip"), ".4f")] * flip
        values += [number(b, "+.2%") for b in e["mean_bias"] or [None] * 3]
        values += [number((e["irradiance_error"] or {}).get(name), ".2%") for name in ("rms", "max")]
        rows.append(render("results_row", name=row_name(row_of(e)),
                           cells=joined(render("data_cell", content=value) for value in values),
                           status=render("failed", text=e["error"]) if e["error"] else "ok"))
    return render("results_table", headers=joined(render("header_cell", text=h) for h in headers),
                  rows=joined(rows, "\n"))


def number(value, spec):
    return NO_VALUE if value is None else format(value, spec)


def series_of(entries, x_axis, colors):
    """[(name, colour, dashed, [(x, y), ...])] of relative MSE, whole (solid) and trimmed (dashed),
    against N or against render time, in order of N; ``colors`` as from row_colors."""
    series = []
    for row in (row for row in rows_of(entries) if row != ("reference",)):
        measured = sorted((e for e in entries if row_of(e) == row and e["rel_mse"] is not None), key=n_of)
        for metric, suffix, dashed in (("rel_mse", "", False), ("rel_mse_trimmed", ", 99.9 %", True)):
            points = [(n_of(e) if x_axis == "n" else e["render_seconds"], e[metric]) for e in measured]
            if points:
                series.append((row_name(row) + suffix, colors[row], dashed, points))
    return series


def time_series(entries, colors):
    """[(name, colour, dashed, points)] of render seconds against N, one line per row."""
    series = []
    for row in (row for row in rows_of(entries) if row != ("reference",)):
        timed = sorted((e for e in entries if row_of(e) == row and e["render_seconds"]), key=n_of)
        if timed:
            series.append((row_name(row), colors[row], False, [(n_of(e), e["render_seconds"]) for e in timed]))
    return series


def irradiance_series(entries, colors, sh9=None):
    """Irradiance error RMS (solid) and max (dashed) against N, one pair per way of placing the lamps
    (its shadow rows share the lamps, so their irradiance too), coloured as the split's first row;
    and ``sh9``, the probe's SH9 irradiance error where measured, as a level line across the lamps' Ns."""
    series = []
    lamp_entries = [e for e in entries if e["method"] == "lamps"]
    for key in sorted({regions_key(e) for e in lamp_entries}, key=regions_order):
        rows = [row for row in rows_of(lamp_entries) if any(regions_key(e) == key and row_of(e) == row
                                                             for e in lamp_entries)]
        by_n = {}
        for e in (e for e in lamp_entries if regions_key(e) == key and e["irradiance_error"] is not None):
            by_n.setdefault(e["count"], e["irradiance_error"])
        name = key.replace("+horizon", ", horizon")
        for metric, suffix, dashed in (("rms", " RMS", False), ("max", " max", True)):
            points = [(n, by_n[n][metric]) for n in sorted(by_n)]
            if points:
                series.append((name + suffix, colors[rows[0]], dashed, points))
    counts = sorted({e["count"] for e in lamp_entries if e["irradiance_error"] is not None})
    if sh9 is not None and counts:
        level = sh9["rms"]
        series.append(("SH9 RMS (9 coefficients)", SH9_COLOR, False, [(counts[0], level), (counts[-1], level)]))
    return series


def log_ticks(low, high):
    """Tick values for a log axis from ``low`` to ``high``: decades, with 2 and 5 when few decades show."""
    decades = math.log10(high / low)
    mantissas = (1, 2, 3, 5) if decades < 1.2 else (1, 2, 5) if decades < 2.5 else (1,)
    ticks = []
    for exponent in range(math.floor(math.log10(low)), math.ceil(math.log10(high)) + 1):
        for mantissa in mantissas:
            value = mantissa * 10.0 ** exponent
            if low <= value * (1 + 1e-9) and value <= high * (1 + 1e-9):
                ticks.append(value)
    return ticks


def plot(series, x_label, y_label, title, x_ticks_at_data=False, size=(460, 300)):
    """A log-log line plot as inline SVG (one line and marker set per series, a legend).

    ``x_ticks_at_data`` labels the x axis at the data's own values (N = 4, 16, 64, 256)."""
    points = [p for *_, pts in series for p in pts if p[0] > 0 and p[1] > 0]
    if not points:
        return render("note", text=f"No {y_label} to plot against {x_label} yet.")
    width, height = size
    legend_rows = (len(series) + 1) // 2  # two entries a row, under the axis label
    left, right, top, bottom = 70, 20, 26, 45 + 16 * legend_rows
    height += 16 * legend_rows
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    x_low, x_high = padded_range(min(xs), max(xs))
    y_low, y_high = padded_range(min(ys), max(ys))

    def scale(value, low, high, length):
        return (math.log10(value) - math.log10(low)) / (math.log10(high) - math.log10(low)) * length

    def sx(x):
        return left + scale(x, x_low, x_high, width - left - right)

    def sy(y):
        return height - bottom - scale(y, y_low, y_high, height - top - bottom)

    x_ticks = sorted(set(xs)) if x_ticks_at_data else log_ticks(x_low, x_high)
    ticks = [render("x_tick", x=f"{sx(x):.1f}", top=top, bottom=height - bottom, label_y=height - bottom + 14,
                    label=f"{x:g}") for x in x_ticks]
    ticks += [render("y_tick", left=left, right=width - right, y=f"{sy(y):.1f}", label_x=left - 4,
                     label_y=f"{sy(y) + 4:.1f}", label=f"{y:g}") for y in log_ticks(y_low, y_high)]
    lines = []
    for index, (name, color, dashed, pts) in enumerate(series):
        pts = [p for p in pts if p[0] > 0 and p[1] > 0]
        dash = render("dashed") if dashed else ""
        lines.append(render("series_line", points=" ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in pts), color=color,
                            dash=dash))
        lines += [render("marker", x=f"{sx(x):.1f}", y=f"{sy(y):.1f}", color=color, name=name, x_value=f"{x:g}",
                         y_value=f"{y:.4g}") for x, y in pts]
        legend_x = left + (index % 2) * (width - left - right) / 2
        legend_y = height - bottom + 52 + 16 * (index // 2)
        lines.append(render("legend_entry", x=f"{legend_x:.0f}", line_end=f"{legend_x + 20:.0f}", line_y=legend_y - 4,
                            color=color, dash=dash, text_x=f"{legend_x + 25:.0f}", y=legend_y, name=name))
    return render("plot", width=width, height=height, x_label=x_label, y_label=y_label, left=left, top=top,
                  frame_width=width - left - right, frame_height=height - top - bottom, title_y=top - 6, title=title,
                  ticks=joined(ticks), x_label_x=(left + width - right) / 2, x_label_y=height - bottom + 32,
                  y_label_y=(top + height - bottom) / 2, series=joined(lines))


def padded_range(low, high):
    """A log range a little wider than the data, never empty."""
    if high <= low:
        return low / 2.0, high * 2.0
    pad = (high / low) ** 0.05
    return low / pad, high * pad


def error_scale():
    """The gradient stops and percent labels of the error images' colour scale, as the page template names them."""
    low, high = ERROR_DECADES
    stops = [render("scale_stop", offset=f"{i / (len(VIRIDIS) - 1):.3f}", red=f"{r * 255:.0f}", green=f"{g * 255:.0f}",
                    blue=f"{b * 255:.0f}") for i, (r, g, b) in enumerate(VIRIDIS)]
    labels = [render("scale_label", x=f"{20 + 360 * (d - low) / (high - low):.0f}", percent=f"{10.0 ** d * 100:g}")
              for d in range(int(low), int(high) + 1)]
    return {"error_scale_stops": joined(stops), "error_scale_labels": joined(labels)}
