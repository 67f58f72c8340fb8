import re

from addon.comparison.report import irradiance_series, log_ticks, plot, row_colors, row_name, rows_of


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
    entries = [lamp_entry("variance", "HARD", None, 4, 0.1), lamp_entry("median-cut", "REGION", 0.5, 4, 0.2),
               lamp_entry("median-cut", "SPREAD", 1.0, 4, 0.2), lamp_entry("median-cut", "HARD", None, 4, 0.2),
               lamp_entry("median-cut", "HARD", None, 4, 0.2, reflections="lamps"),
               lamp_entry("median-cut", "HARD", None, 4, 0.2, horizon=True),
               lamp_entry("median-cut", "REGION", 1.0, 4, 0.2, engine="EEVEE"), world_entry("EEVEE", 16),
               world_entry("CYCLES", 4)]
    assert [row_name(row) for row in rows_of(entries)] == [
        "Cycles world HDRI", "Cycles median-cut, hard", "Cycles median-cut, hard, lamps only",
        "Cycles median-cut, region ×0.5", "Cycles median-cut, spread ×1", "Cycles median-cut, horizon, hard",
        "Cycles variance, hard", "EEVEE world HDRI", "EEVEE median-cut, region ×1"]
    assert len(set(row_colors(entries).values())) == 9


def test_the_irradiance_plot_has_one_rms_and_one_max_line_per_way_of_placing_the_lamps():
    entries = [lamp_entry("median-cut", softness, scale, count, rms, engine)
               for softness, scale in (("HARD", None), ("REGION", 0.5)) for count, rms in ((4, 0.3), (16, 0.1))
               for engine in ("CYCLES", "EEVEE")]
    entries.append(lamp_entry("median-cut", "HARD", None, 16, 0.02, horizon=True))
    entries.append(lamp_entry("variance", "HARD", None, 16, 0.05) | {"irradiance_error": None})  # an old light list
    series = irradiance_series(entries, row_colors(entries))
    assert [(name, dashed, points) for name, _, dashed, points in series] == [
        ("median-cut RMS", False, [(4, 0.3), (16, 0.1)]), ("median-cut max", True, [(4, 0.6), (16, 0.2)]),
        ("median-cut, horizon RMS", False, [(16, 0.02)]), ("median-cut, horizon max", True, [(16, 0.04)])]
