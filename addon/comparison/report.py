"""index.html: the comparison as one page that needs no network and no script.

Pictures are the PNGs next to it in --out (referenced by relative path, so the folder is the
unit to copy); plots are inline SVG drawn here, so the page depends on nothing but a browser.
"""

import datetime
import html
import math
import os

from ..core.light_list import write_bytes_atomically
from .imaging import ERROR_DECADES, VIRIDIS
from .options import ENGINES, LAMP_METHODS, REFLECTIONS, SHADOW_SOFTNESS, shadow_label

PAGE = "index.html"
SPLIT_NAMES = {"median-cut": "Median-cut", "variance": "Variance-cut"}
ENGINE_NAMES = {"CYCLES": "Cycles", "EEVEE": "EEVEE"}
WORLD_COLORS = {"CYCLES": "#1f77b4", "EEVEE": "#17becf"}
LAMP_COLORS = ("#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#bcbd22", "#7f7f7f", "#aec7e8")

STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; color: #222; max-width: 110em; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
th, td { border: 1px solid #ddd; padding: 0.25em 0.5em; text-align: right; vertical-align: top; }
th { background: #f4f4f4; } td.text, th.text { text-align: left; } table.results td:first-child { white-space: nowrap; }
table.grid { width: 100%; table-layout: fixed; } table.grid td { text-align: center; }
table.grid img { width: 100%; display: block; }
table.grid th.text { width: 9em; } table.grid th.group { text-align: left; background: #e8eef6; } figure { margin: 0; } figcaption { font-size: 0.85em; color: #555; }
.overlays { display: flex; flex-wrap: wrap; gap: 0.75em; } .overlays figure { width: 24%; min-width: 14em; }
.overlays img { width: 100%; image-rendering: pixelated; }
.failed { color: #b00; font-weight: bold; } .plots { display: flex; flex-wrap: wrap; gap: 1.5em; }
.note { color: #555; max-width: 60em; }
"""


def write_page(out, document):
    """Write ``out``/index.html for a results.json document (atomically, like every output)."""
    write_bytes_atomically(os.path.join(out, PAGE), page(document).encode("utf-8"))


def page(document):
    settings = document["settings"]
    renders = document["renders"]
    width, height = settings["resolution"]
    rotation = " ".join(f"{angle:g}" for angle in settings["rotation"])
    failed = [e for e in renders if e["error"]]
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        "<title>Median Cut Lights: world HDRI against lamp constellations</title>",
        f"<style>{STYLE}</style></head><body>",
        "<h1>World HDRI against median-cut lamp constellations</h1>",
        f'<p class="note">Scene {esc(os.path.basename(document["scene"]))}'
        f"{', every material a grey diffuse one' if settings.get('materials') == 'diffuse' else ''}, rendered "
        f"with {esc(' and '.join(ENGINE_NAMES[e] for e in settings.get('engines', ['CYCLES'])))}, "
        f"{width}&times;{height} pixels, probe rotation {esc(rotation)}&deg;, "
        f"Blender {esc(settings['blender'])}, {settings['cpu_count']} CPU threads ({esc(settings['machine'])}); "
        f"page written {datetime.datetime.now().strftime('%Y-%m-%d %H:%M')}. Every render uses seed 0, no "
        "denoising and no adaptive sampling (EEVEE has no seed: it is deterministic). Errors are measured "
        "against each probe's reference, a world-lit Cycles render with many samples, whatever the engine of "
        "the render. <em>N</em> is the number of samples per pixel for Cycles' world HDRI and the number of "
        "sun lamps for the lamp constellations. Lamp rows are named by their engine, how the probe was split "
        "(median-cut or variance, <em>horizon</em> where it was cut at the horizon first) and their shadows: "
        "<em>hard</em> suns have angle 0, <em>region &times;s</em> suns are s times as wide as the part of the "
        "sky each stands for, <em>spread &times;s</em> suns s times as wide as the cone its light is spread "
        "over. Lamps light diffuse surfaces and reflections see the world HDRI (the add-on's World in "
        "Reflections) unless the row says <em>lamps only</em>: then the world is seen by the camera alone.</p>",
    ]
    if failed:
        parts.append(f'<p class="failed">{len(failed)} render(s) failed: see the tables below.</p>')
    parts.append(error_legend())
    colors = row_colors(renders)
    for probe in document["probes"]:
        entries = [e for e in renders if e["probe"] == probe["path"]]
        parts += probe_section(probe, entries, colors)
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def probe_section(probe, entries, colors):
    name = probe.get("name") or os.path.basename(probe["path"])  # as much of the path as tells probes apart
    size = f", {probe['width']}&times;{probe['height']}" if "width" in probe else ""
    parts = [f'<h2 id="{esc(probe["label"])}">{esc(name)}</h2>',
             f'<p class="note">{esc(probe["path"])}{size}; all pictures of this probe share one exposure '
             f"(&times;{probe['exposure']:.4g}).</p>"]
    for regions, overlays in sorted(probe["overlays"].items(), key=lambda item: regions_order(item[0])):
        split, _, horizon = regions.partition("+")
        parts.append(f'<h3>{SPLIT_NAMES[split]} regions{" cut at the horizon first" if horizon else ""} and lamp '
                     'positions</h3><div class="overlays">')
        for count, path in sorted(overlays.items(), key=lambda item: int(item[0])):
            parts.append(f'<figure><img src="{esc(path)}" alt="{esc(regions)} regions for {count} lamps">'
                         f"<figcaption>{count} regions; green crosses mark the lamps</figcaption></figure>")
        parts.append("</div>")
    if probe.get("overlay_error"):
        parts.append(f'<p class="failed">No region overlay: {esc(probe["overlay_error"])}</p>')
    parts += image_grid(entries)
    parts += results_table(entries)
    parts.append('<div class="plots">')
    parts.append(plot(series_of(entries, "n", colors), "N (samples per pixel or lamps)", "relative MSE",
                      f"{name}: error against N", x_ticks_at_data=True))
    parts.append(plot(series_of(entries, "seconds", colors), "render time (s)", "relative MSE",
                      f"{name}: error against render time"))
    parts.append(plot(time_series(entries, colors), "N (samples per pixel or lamps)", "render time (s)",
                      f"{name}: time per frame against N", x_ticks_at_data=True))
    parts.append(plot(irradiance_series(entries, colors), "N (lamps)", "irradiance error",
                      f"{name}: irradiance error against N", x_ticks_at_data=True))
    parts.append("</div>")
    return parts


def n_of(entry):
    return entry["count"] if entry["method"] == "lamps" else entry["samples"]


def row_of(entry):
    """("reference",), (engine, "world") or for lamps (engine, "lamps", split, horizon_split, shadow_softness,
    angle_scale, reflections): ("EEVEE", "lamps", "median-cut", False, "REGION", 0.5, "world")."""
    if entry["method"] == "lamps":
        return (entry["engine"], "lamps", entry["split"], entry["horizon_split"], entry["shadow_softness"],
                entry["angle_scale"], entry["reflections"])
    if entry["method"] == "world":
        return entry["engine"], "world"
    return ("reference",)


def row_order(row):
    """The reference; then per engine its world HDRI, then its lamps by way of placing them, without the
    horizon split first, hard before region before spread, widest first, world reflections first."""
    if row == ("reference",):
        return (0,)
    if row[1] == "world":
        return (1, ENGINES.index(row[0]), 0)
    engine, _, split, horizon, softness, scale, reflections = row
    return (1, ENGINES.index(engine), 1, LAMP_METHODS.index(split), bool(horizon), SHADOW_SOFTNESS.index(softness),
            -(scale or 0.0), REFLECTIONS.index(reflections))


def rows_of(entries):
    return sorted({row_of(e) for e in entries}, key=row_order)


def regions_key(entry):
    """The lamps' regions of a lamp entry, shared by its engine, shadow and reflection rows:
    "median-cut", or "median-cut+horizon" where the probe was cut at the horizon first."""
    return entry["split"] + ("+horizon" if entry["horizon_split"] else "")


def regions_order(key):
    split, _, horizon = key.partition("+")
    return LAMP_METHODS.index(split), bool(horizon)


def row_name(row):
    """"reference", "Cycles world HDRI", "EEVEE median-cut, hard", "Cycles variance, horizon, region ×0.5,
    lamps only"."""
    if row == ("reference",):
        return "reference"
    if row[1] == "world":
        return f"{ENGINE_NAMES[row[0]]} world HDRI"
    engine, _, split, horizon, softness, scale, reflections = row
    return (f"{ENGINE_NAMES[engine]} {split}{', horizon' if horizon else ''}, {shadow_label(softness, scale)}"
            + (", lamps only" if reflections == "lamps" else ""))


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
    header = "".join(f"<th>N = {n}</th>" for n in columns)
    span = max(len(columns), 1) + 1
    rows = ["<h3>Renders and their error against the reference</h3>",
            f'<table class="grid"><tr><th class="text">method</th>{header}</tr>']
    for entry in (e for e in entries if e["method"] == "reference"):
        rows.append(f'<tr><th class="text">reference<br>Cycles, {entry["samples"]} spp</th>'
                    f'<td colspan="{span - 1}" style="text-align:left">'
                    f'<div style="width:45%">{cell(entry)}</div></td></tr>')
    for engine, engine_rows in engine_groups(entries):
        rows.append(f'<tr><th class="text group" colspan="{span}">{ENGINE_NAMES[engine]}</th></tr>')
        for row in engine_rows:
            by_n = {n_of(e): e for e in entries if row_of(e) == row}
            samples = next(iter(by_n.values()))["samples"]
            label = esc(row_name(row)) + ("" if row[1:] == ("world",) and engine == "CYCLES"
                                          else f"<br>{samples} {'spp' if engine == 'CYCLES' else 'samples'}")
            cells = "".join(f"<td>{cell(by_n[n]) if n in by_n else ''}</td>" for n in columns)
            rows.append(f'<tr><th class="text">{label}</th>{cells}</tr>')
    rows.append("</table>")
    return rows


def cell(entry):
    if entry["error"]:
        return f'<span class="failed">failed: {esc(entry["error"])}</span>'
    what = f"{ENGINE_NAMES[entry['engine']]}, "
    if entry["method"] == "lamps":
        what += (f"{entry['count']} {entry['split']}{' horizon-split' if entry['horizon_split'] else ''} lamps, "
                 f"{shadow_label(entry['shadow_softness'], entry['angle_scale'])}, "
                 + ("lamps only, " if entry["reflections"] == "lamps" else ""))
    caption = f"{what}{entry['samples']} {'spp' if entry['engine'] == 'CYCLES' else 'samples'}, " \
              f"{entry['render_seconds']:.1f} s"
    if entry["rel_mse"] is not None:
        caption += f", relMSE {entry['rel_mse']:.3g}"
    parts = [f'<figure><img src="{esc(entry["image"])}" alt="{esc(caption)}">']
    if entry["error_image"]:
        parts.append(f'<img src="{esc(entry["error_image"])}" alt="error of {esc(caption)}">')
    links = [f'<a href="{esc(entry["exr"])}">EXR</a>']
    if entry.get("lights"):
        links.append(f'<a href="{esc(entry["lights"])}">light list</a>')
    parts.append(f"<figcaption>{esc(caption)} &middot; {' &middot; '.join(links)}</figcaption></figure>")
    return "".join(parts)


def results_table(entries):
    flip = any(e.get("flip") is not None for e in entries)  # only where flip-evaluator is installed
    headers = ["N", "spp", "render s", "lamps s", "RMSE", "relative MSE", "relative MSE, best 99.9 %"]
    headers += ["HDR-FLIP"] * flip + ["bias R", "bias G", "bias B", "irradiance error RMS", "irradiance error max"]
    rows = ["<h3>Times and errors</h3>",
            '<table class="results"><tr><th class="text">method</th>'
            + "".join(f"<th>{h}</th>" for h in headers) + '<th class="text">status</th></tr>']
    for e in sorted(entries, key=lambda e: (row_order(row_of(e)), n_of(e))):
        values = [n_of(e) if e["method"] != "reference" else "&ndash;", e["samples"],
                  number(e["render_seconds"], ".2f"), number(e["setup_seconds"], ".3f"), number(e["rmse"], ".4g"),
                  number(e["rel_mse"], ".4g"), number(e["rel_mse_trimmed"], ".4g")]
        values += [number(e.get("flip"), ".4f")] * flip
        values += [number(b, "+.2%") for b in e["mean_bias"] or [None] * 3]
        values += [number((e["irradiance_error"] or {}).get(name), ".2%") for name in ("rms", "max")]
        status = f'<span class="failed">{esc(e["error"])}</span>' if e["error"] else "ok"
        rows.append(f'<tr><td class="text">{esc(row_name(row_of(e)))}</td>'
                    + "".join(f"<td>{v}</td>" for v in values) + f'<td class="text">{status}</td></tr>')
    rows.append("</table>")
    return rows


def number(value, spec):
    return "&ndash;" if value is None else format(value, spec)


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


def irradiance_series(entries, colors):
    """Irradiance error RMS (solid) and max (dashed) against N, one pair per way of placing the lamps
    (its shadow rows share the lamps, so their irradiance too), coloured as the split's first row."""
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
        return f'<p class="note">No {esc(y_label)} to plot against {esc(x_label)} yet.</p>'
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

    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'role="img" aria-label="{esc(y_label)} against {esc(x_label)}" style="font: 11px sans-serif">',
             f'<rect x="{left}" y="{top}" width="{width - left - right}" height="{height - top - bottom}" '
             'fill="none" stroke="#888"/>',
             f'<text x="{left}" y="{top - 6}" style="font-weight: bold">{esc(title)}</text>']
    x_ticks = sorted(set(xs)) if x_ticks_at_data else log_ticks(x_low, x_high)
    for x in x_ticks:
        parts.append(f'<line x1="{sx(x):.1f}" x2="{sx(x):.1f}" y1="{top}" y2="{height - bottom}" stroke="#eee"/>'
                     f'<text x="{sx(x):.1f}" y="{height - bottom + 14}" text-anchor="middle">{x:g}</text>')
    for y in log_ticks(y_low, y_high):
        parts.append(f'<line x1="{left}" x2="{width - right}" y1="{sy(y):.1f}" y2="{sy(y):.1f}" stroke="#eee"/>'
                     f'<text x="{left - 4}" y="{sy(y) + 4:.1f}" text-anchor="end">{y:g}</text>')
    parts.append(f'<text x="{(left + width - right) / 2}" y="{height - bottom + 32}" '
                 f'text-anchor="middle">{esc(x_label)}</text>'
                 f'<text transform="translate(14 {(top + height - bottom) / 2}) rotate(-90)" '
                 f'text-anchor="middle">{esc(y_label)}</text>')
    for index, (name, color, dashed, pts) in enumerate(series):
        pts = [p for p in pts if p[0] > 0 and p[1] > 0]
        path = " ".join(f"{sx(x):.1f},{sy(y):.1f}" for x, y in pts)
        dash = ' stroke-dasharray="5 3"' if dashed else ""
        parts.append(f'<polyline points="{path}" fill="none" stroke="{color}" stroke-width="2"{dash}/>')
        parts += [f'<circle cx="{sx(x):.1f}" cy="{sy(y):.1f}" r="3.5" fill="{color}"><title>{esc(name)}: '
                  f"{x:g}, {y:.4g}</title></circle>" for x, y in pts]
        legend_x = left + (index % 2) * (width - left - right) / 2
        legend_y = height - bottom + 52 + 16 * (index // 2)
        parts.append(f'<line x1="{legend_x:.0f}" x2="{legend_x + 20:.0f}" y1="{legend_y - 4}" '
                     f'y2="{legend_y - 4}" stroke="{color}" stroke-width="2"{dash}/>'
                     f'<text x="{legend_x + 25:.0f}" y="{legend_y}">{esc(name)}</text>')
    parts.append("</svg>")
    return "".join(parts)


def padded_range(low, high):
    """A log range a little wider than the data, never empty."""
    if high <= low:
        return low / 2.0, high * 2.0
    pad = (high / low) ** 0.05
    return low / pad, high * pad


def error_legend():
    low, high = ERROR_DECADES
    stops = "".join(f'<stop offset="{i / (len(VIRIDIS) - 1):.3f}" stop-color="rgb({r * 255:.0f},{g * 255:.0f},'
                    f'{b * 255:.0f})"/>' for i, (r, g, b) in enumerate(VIRIDIS))
    labels = "".join(f'<text x="{20 + 360 * (d - low) / (high - low):.0f}" y="44" text-anchor="middle">'
                     f"{10.0 ** d * 100:g}%</text>" for d in range(int(low), int(high) + 1))
    return ('<h3>Reading the error images</h3><p class="note">Each error image shows |Y(render) &minus; '
            "Y(reference)| per pixel, divided by the reference's mean luminance Y, on a log scale. Scattered "
            "bright pixels are noise; smooth structure (shadows in the wrong place, missing reflections) is "
            "bias. Relative MSE is mean((x &minus; r)&sup2; / (r&sup2; + &epsilon;)) with &epsilon; = 0.01 "
            "&middot; mean(r)&sup2;, averaged over pixels; the dashed lines and the &ldquo;best 99.9 %&rdquo; "
            "column leave out the 0.1 % of pixels with the largest error, where single-pixel glints of the "
            "delta suns in the clear coat and fireflies can outweigh all the rest. Bias is the relative "
            "difference of each channel's mean. HDR-FLIP, where the flip-evaluator package is installed, is "
            "NVIDIA's perceptual difference of HDR images (0: alike, 1: as different as can be). The irradiance "
            "error needs no render: for 1,000 normals spread over the sphere it compares the diffuse light "
            "the lamps give with the probe's, relative to the probe's mean, as RMS and maximum over the normals; "
            "it does not depend on the shadows.</p>"
            f'<svg xmlns="http://www.w3.org/2000/svg" width="400" height="50" style="font: 11px sans-serif">'
            f'<defs><linearGradient id="viridis">{stops}</linearGradient></defs>'
            f'<rect x="20" y="5" width="360" height="24" fill="url(#viridis)"/>{labels}</svg>')


def esc(text):
    return html.escape(str(text), quote=True)
