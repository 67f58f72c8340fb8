"""Numbers on the command line as a user types them, negative and in scientific notation included."""

import math

import pytest
from hypothesis import given, strategies as st

from addon.comparison.options import build_parser as build_compare_parser
from addon.extract import build_parser as build_extract_parser

finite = st.floats(allow_nan=False, allow_infinity=False, min_value=-1e300, max_value=1e300)
spelled = st.sampled_from([repr, "{:e}".format, "{:E}".format, "{:.3e}".format, "{:g}".format])


@given(st.lists(finite, min_size=3, max_size=3), st.lists(spelled, min_size=3, max_size=3))
def test_extract_rotation_takes_any_spelling_of_a_number(angles, spellings):
    texts = [spell(angle) for angle, spell in zip(angles, spellings)]
    options = build_extract_parser().parse_args(["probe.exr", "-o", "out.json", "--rotation", *texts])
    assert options.rotation == [float(text) for text in texts]
    assert all(math.isclose(parsed, angle, rel_tol=1e-3, abs_tol=1e-300)
               for parsed, angle in zip(options.rotation, angles))


def test_negative_scientific_notation_reaches_the_comparison_options():
    options = build_compare_parser().parse_args(["--rotation", "-1e-3", "-.5", "-2E+1", "--sky", "-1.5e1", "-45"])
    assert options.rotation == [-0.001, -0.5, -20.0] and options.sky == [[-15.0, -45.0]]


@pytest.mark.parametrize("text", ["-inf", "-Infinity"])
def test_a_negative_non_finite_number_is_named_not_taken_for_an_option(capsys, text):
    with pytest.raises(SystemExit) as exit_:
        build_extract_parser().parse_args(["probe.exr", "-o", "out.json", "--rotation", text, "0", "0"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.strip().endswith(f"argument --rotation: {text!r} is not a finite number")


def test_an_unknown_option_is_still_an_option(capsys):
    with pytest.raises(SystemExit):
        build_extract_parser().parse_args(["probe.exr", "-o", "out.json", "-e5"])
    assert "unrecognized arguments: -e5" in capsys.readouterr().err
