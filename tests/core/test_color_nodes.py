"""Colour nodes on an HDRI's pixels (addon/core/color_nodes.py), against values derived by hand and
Python's colorsys; tests/blender/test_graded_worlds.py checks every operation against Cycles' own render."""

import colorsys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from addon.core.color_nodes import (BLENDS, BrightContrast, Gamma, HueSaturationValue, Invert, Math, MixColor,
                                    RGBCurves, VectorMath, apply_grading, graded_radiance, grading_key, hsv_to_rgb,
                                    rgb_to_hsv)
from addon.core.probe import ProbeError

channels = st.floats(0.0, 50.0, allow_nan=False, width=32)
colours = st.tuples(channels, channels, channels)
units = st.floats(0.0, 1.0, allow_nan=False)


def one(operation, rgb):
    return apply_grading(np.asarray([rgb], np.float32), [operation])[0].tolist()


def identity_curves(extrapolate, size=257):
    ramp = np.linspace(0.0, 1.0, size)
    return RGBCurves(tuple((v, v, v) for v in ramp.tolist()), 0.0, 1.0, extrapolate, 1.0)


@settings(max_examples=200)
@given(colours)
def test_rgb_to_hsv_is_colorsys(rgb):
    (h, s, v), (expected_h, expected_s, expected_v) = rgb_to_hsv(np.asarray(rgb, np.float32)), colorsys.rgb_to_hsv(*rgb)
    assert [s, v] == pytest.approx([expected_s, expected_v], abs=2e-6, rel=2e-6)
    assert min(abs(h - expected_h), 1.0 - abs(h - expected_h)) <= 2e-6  # hue is an angle: 1 is 0


@settings(max_examples=200)
@given(st.floats(0.0, 0.999, allow_nan=False), units, st.floats(0.0, 50.0, allow_nan=False))
def test_hsv_to_rgb_is_colorsys(h, s, v):
    assert hsv_to_rgb(np.asarray([h, s, v], np.float32)).tolist() == pytest.approx(colorsys.hsv_to_rgb(h, s, v),
                                                                                    abs=1e-5 * (1 + v))


def test_hue_saturation_value_by_hand():
    assert one(HueSaturationValue(0.5 + 1 / 3, 1.0, 1.0, 1.0), (1.0, 0.0, 0.0)) == pytest.approx([0, 1, 0], abs=1e-6)
    assert one(HueSaturationValue(0.5, 0.0, 2.0, 1.0), (3.0, 1.0, 2.0)) == pytest.approx([6, 6, 6])
    assert one(HueSaturationValue(0.5, 1.0, 1.0, 1.0), (3.0, 1.0, 2.0)) == pytest.approx([3, 1, 2])
    # Fac 0.5 halfway between the input and a desaturated (grey at the maximum) output
    assert one(HueSaturationValue(0.5, 0.0, 1.0, 0.5), (4.0, 0.0, 2.0)) == pytest.approx([4, 2, 3])
    # saturation times 4 clamps at 1: the minimum channel goes to 0
    assert one(HueSaturationValue(0.5, 4.0, 1.0, 1.0), (2.0, 1.0, 1.5)) == pytest.approx([2, 0, 1], abs=1e-6)


@settings(max_examples=100)
@given(colours, units, st.floats(0.0, 3.0), st.floats(0.0, 3.0), units)
def test_hue_saturation_value_is_never_negative_and_value_scales_the_maximum(rgb, hue, saturation, value, fac):
    out = one(HueSaturationValue(hue, saturation, value, fac), rgb)
    assert min(out) >= 0.0
    if fac == 1.0:
        assert max(out) == pytest.approx(max(rgb) * value, rel=1e-5, abs=1e-5)


def test_brightness_contrast_by_hand():
    assert one(BrightContrast(0.1, 0.2), (0.5, 0.0, 2.0)) == pytest.approx([0.6, 0.0, 2.4])  # 1.2 c + 0.1 - 0.1
    assert one(BrightContrast(-1.0, 0.0), (0.5, 1.0, 3.0)) == pytest.approx([0.0, 0.0, 2.0])  # clamped at 0


def test_gamma_by_hand():
    assert one(Gamma(0.5), (4.0, 0.25, 0.0)) == pytest.approx([2.0, 0.5, 0.0])
    assert one(Gamma(0.0), (4.0, 0.25, 0.0)) == [1.0, 1.0, 1.0]
    assert one(Gamma(2.0), (-3.0, 3.0, 1.0)) == pytest.approx([-3.0, 9.0, 1.0])  # a negative channel is kept


def test_invert_by_hand():
    assert one(Invert(1.0), (0.25, 3.0, 1.0)) == pytest.approx([0.75, -2.0, 0.0])
    assert one(Invert(0.5), (0.25, 3.0, 1.0)) == pytest.approx([0.5, 0.5, 0.5])


@settings(max_examples=100)
@given(st.floats(-5.0, 5.0, allow_nan=False, width=32))
def test_identity_curves_extrapolate_or_clamp(value):
    assert one(identity_curves(True), (value,) * 3) == pytest.approx([value] * 3, abs=1e-5)
    assert one(identity_curves(False), (value,) * 3) == pytest.approx([min(max(value, 0.0), 1.0)] * 3, abs=1e-6)


def test_curves_interpolate_between_table_entries_per_channel():
    x = np.linspace(0.0, 1.0, 257)
    table = tuple(zip((x * x).tolist(), (1.0 - x).tolist(), (0.5 * x).tolist()))
    curves = RGBCurves(table, 0.0, 1.0, True, 1.0)
    between = (x[100] + x[101]) / 2
    assert one(curves, (x[64], between, 0.5)) == pytest.approx([x[64] ** 2, 1.0 - between, 0.25], abs=1e-6)
    assert one(curves, (x[100], x[100], x[100]))[0] == pytest.approx(x[100] ** 2, abs=1e-7)
    mid = one(curves, (between, 0.0, 0.0))[0]
    assert mid == pytest.approx((x[100] ** 2 + x[101] ** 2) / 2, abs=1e-7) and mid != pytest.approx(between ** 2,
                                                                                                     abs=1e-7)
    # beyond the range, along the table's last segment
    slope = (x[256] ** 2 - x[255] ** 2) * 256
    assert one(curves, (1.5, 0.0, 0.0))[0] == pytest.approx(1.0 + 0.5 * slope, rel=1e-5)
    # a range other than [0, 1]: the table spans [min_x, max_x]
    wide = RGBCurves(identity_curves(True).table, -1.0, 3.0, False, 1.0)
    assert one(wide, (1.0, -1.0, 3.0)) == pytest.approx([0.5, 0.0, 1.0], abs=1e-6)
    half = RGBCurves(table, 0.0, 1.0, True, 0.5)
    assert one(half, (x[64], 0.0, 0.0))[0] == pytest.approx((x[64] + x[64] ** 2) / 2, abs=1e-6)


@pytest.mark.parametrize("blend, fac, expected", [
    ("SUBTRACT", 1.0, [1.0, -1.5, 0.5]),
    ("DIFFERENCE", 1.0, [1.0, 1.5, 0.5]),
    ("DARKEN", 1.0, [1.0, 0.5, 0.5]),
    ("LIGHTEN", 1.0, [2.0, 2.0, 1.0]),
    ("DIVIDE", 1.0, [2.0, 0.25, 2.0]),
    ("LINEAR_LIGHT", 0.5, [2.5, 2.0, 1.0]),
    ("OVERLAY", 1.0, [1.0, 2.0, 1.0]),
    ("EXCLUSION", 1.0, [0.0, 0.5, 0.5]),
])
def test_mix_blends_by_hand(blend, fac, expected):
    assert one(MixColor(blend, fac, (1.0, 2.0, 0.5), "A", True, False), (2.0, 0.5, 1.0)) == pytest.approx(expected)


def test_mix_multiply_add_and_screen_by_hand():
    image = (2.0, 0.5, 1.0)
    assert one(MixColor("MULTIPLY", 1.0, (2.0, 0.5, 3.0), "A", True, False), image) == pytest.approx([4, 0.25, 3])
    assert one(MixColor("ADD", 0.5, (2.0, 0.5, 3.0), "A", True, False), image) == pytest.approx([3, 0.75, 2.5])
    assert one(MixColor("SCREEN", 1.0, (0.5, 0.5, 0.5), "A", True, False), (0.5, 0.0, 1.0)) == pytest.approx(
        [0.75, 0.5, 1.0])
    assert one(MixColor("MIX", 0.25, (4.0, 0.0, 1.0), "A", True, False), image) == pytest.approx([2.5, 0.375, 1.0])


def test_mix_input_b_factor_and_result_clamps():
    image = (2.0, 0.5, 1.0)
    assert one(MixColor("MIX", 0.0, (0.1, 0.2, 0.3), "B", True, False), image) == pytest.approx([0.1, 0.2, 0.3])
    assert one(MixColor("SUBTRACT", 1.0, (3.0, 3.0, 3.0), "B", True, False), image) == pytest.approx([1, 2.5, 2])
    assert one(MixColor("MIX", 2.0, (0.0, 0.0, 0.0), "A", False, False), image) == pytest.approx([-2, -0.5, -1])
    assert one(MixColor("MIX", 2.0, (0.0, 0.0, 0.0), "A", True, False), image) == pytest.approx([0, 0, 0])
    assert one(MixColor("ADD", 1.0, (0.0, 0.6, 0.0), "A", True, True), image) == pytest.approx([1, 1, 1])


@settings(max_examples=100)
@given(colours, colours, units, st.sampled_from(sorted(BLENDS)))
def test_every_blend_is_the_first_colour_at_factor_zero_and_finite(image, other, fac, blend):
    """Cycles' blends start at A for t = 0 (but Dodge and Burn, which clamp to [0, 1])."""
    out = one(MixColor(blend, fac, other, "A", True, False), image)
    assert np.isfinite(out).all()
    if blend not in ("DODGE", "BURN"):
        assert one(MixColor(blend, 0.0, other, "A", True, False), image) == pytest.approx(list(image), rel=1e-5,
                                                                                           abs=1e-5)


def test_vector_math_by_hand():
    image = (2.0, 0.5, 1.0)
    assert one(VectorMath("MULTIPLY", (None, (2.0, 4.0, 0.5)), 1.0), image) == pytest.approx([4.0, 2.0, 0.5])
    assert one(VectorMath("SCALE", (None,), 3.0), image) == pytest.approx([6.0, 1.5, 3.0])
    assert one(VectorMath("DIVIDE", ((1.0, 1.0, 1.0), None), 1.0), (2.0, 0.0, 4.0)) == [0.5, 0.0, 0.25]


def test_math_converts_a_colour_to_its_luminance_and_a_vector_to_its_average():
    luma = 0.2126 * 1.0 + 0.7152 * 2.0 + 0.0722 * 4.0
    assert one(Math("MULTIPLY", (None, 2.0), False, "RGBA"), (1.0, 2.0, 4.0)) == pytest.approx([2 * luma] * 3)
    assert one(Math("MULTIPLY", (None, 2.0), False, "VECTOR"), (1.0, 2.0, 4.0)) == pytest.approx([14 / 3] * 3)
    assert one(Math("SUBTRACT", (1.0, None), True, "VALUE"), (3.0, 3.0, 3.0)) == [0.0, 0.0, 0.0]
    assert one(Math("POWER", (None, 0.5), False, "VALUE"), (-4.0,) * 3) == [0.0, 0.0, 0.0]  # safe_powf
    assert one(Math("POWER", (None, 2.0), False, "VALUE"), (-4.0,) * 3) == [16.0, 16.0, 16.0]
    assert one(Math("DIVIDE", (None, 0.0), False, "VALUE"), (4.0,) * 3) == [0.0, 0.0, 0.0]  # safe_divide


def test_grading_applies_the_texture_side_first():
    gamma_then_scale = apply_grading(np.float32([[4.0, 1.0, 9.0]]), [Gamma(0.5), VectorMath("SCALE", (None,), 3.0)])
    assert gamma_then_scale.tolist() == [[6.0, 3.0, 9.0]]
    assert apply_grading(np.float32([[4.0, 1.0, 9.0]]), []).tolist() == [[4.0, 1.0, 9.0]]


def test_grading_key_tells_settings_apart_but_not_node_names():
    assert grading_key([Gamma(2.0, node="a")]) == grading_key([Gamma(2.0, node="b")])
    assert grading_key([Gamma(2.0)]) != grading_key([Gamma(2.5)])
    assert grading_key([identity_curves(True)]) != grading_key([identity_curves(False)])
    curves = identity_curves(True)
    changed = RGBCurves(((0.5, 0.0, 0.0),) + curves.table[1:], 0.0, 1.0, True, 1.0)
    assert grading_key([curves]) != grading_key([changed])


def test_graded_radiance_grades_in_bands_and_keeps_its_input():
    radiance = np.random.default_rng(3).uniform(0.0, 4.0, (300, 600, 3)).astype(np.float32)
    kept = radiance.copy()
    grading = [HueSaturationValue(0.6, 0.7, 1.2, 0.9), BrightContrast(0.1, 0.3)]
    graded = graded_radiance(radiance, grading, "Image 'x'")
    assert np.array_equal(radiance, kept)
    assert graded.dtype == np.float32 and np.array_equal(graded, apply_grading(radiance, grading))


def test_graded_radiance_refuses_negative_nan_and_black():
    radiance = np.full((4, 8, 3), 0.5, np.float32)
    radiance[0, 0] = 3.0
    with pytest.raises(ProbeError, match=r"^Image 'x' through 'Invert': the colour nodes make 1 of 32 pixels negative"):
        graded_radiance(radiance, [Invert(1.0, node="Invert")], "Image 'x' through 'Invert'")
    with pytest.raises(ProbeError, match="NaN or infinite"):
        graded_radiance(radiance, [Gamma(1000.0)], "Image 'x'")
    with pytest.raises(ProbeError, match="every pixel black"):
        graded_radiance(radiance, [VectorMath("SCALE", (None,), 0.0)], "Image 'x'")
