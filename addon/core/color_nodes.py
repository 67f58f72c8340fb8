"""Colour nodes between an Environment Texture and its Background, evaluated on the HDRI's pixels.

Artists grade HDRIs with Hue/Saturation/Value, Brightness/Contrast, Gamma, RGB Curves, Invert, Mix
Color, Vector Math and Math nodes. With fixed parameters each of them is a function of the
pixel's colour alone, so the graded world is the graded image, and grading the pixels is exact
where a world bake is noisy and slower (docs/measurements.md, "Graded HDRIs"). Every operation is
computed in float32 in the order Cycles' SVM kernels compute it (intern/cycles/kernel/svm/:
hsv.h, brightness.h, gamma.h, invert.h, ramp.h, mix.h, color_util.h, math_util.h, convert.h;
rgb_to_hsv and hsv_to_rgb from util/color.h). A Math node takes a float: a colour reaching it
is converted to its luminance (convert.h, NODE_CONVERT_CF), a vector to its average; its result
reaches a colour input as grey.

The grading is per pixel, after the texture lookup in Cycles but before it here: on an image
with Linear or Cubic interpolation a non-linear grading moves light by the difference between
grading the interpolated texel and interpolating the graded ones, far below render noise for
images of a sensible size; with Closest interpolation it is exact.
"""

import hashlib
from dataclasses import dataclass, field, fields

import numpy as np

from .color import REC709_LUMA
from .parallel import bands, in_threads
from .probe import BAND_PIXELS, ProbeError, allocate

F32 = np.float32
ONE = F32(1.0)


def _saturate(x):
    return np.clip(x, F32(0.0), ONE)


def _interp(a, b, t):
    """Cycles' interp(a, b, t) = (1 - t) * a + t * b."""
    return (ONE - t) * a + t * b


def rgb_to_hsv(rgb):
    """util/color.h rgb_to_hsv on the last axis (float32)."""
    r, g, b = np.ascontiguousarray(np.moveaxis(rgb, -1, 0))  # one plane per channel: faster arithmetic
    cmax = np.maximum(r, np.maximum(g, b))
    cmin = np.minimum(r, np.minimum(g, b))
    cdelta = cmax - cmin
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cmax != 0.0, cdelta / cmax, F32(0.0)).astype(F32)
        cr, cg, cb = ((cmax - c) / cdelta for c in (r, g, b))
    h = np.where(r == cmax, cb - cg, np.where(g == cmax, F32(2.0) + cr - cb, F32(4.0) + cg - cr)) / F32(6.0)
    h = np.where(h < 0.0, h + ONE, h)
    h = np.where(s != 0.0, h, F32(0.0)).astype(F32)
    return np.stack([h, s, cmax], axis=-1)


# hsv_to_rgb's (r, g, b) in each sextant of the hue, as indices into (v, t, p, q); the last for any other.
SEXTANTS = np.array([[0, 1, 2], [3, 0, 2], [2, 0, 1], [2, 3, 0], [1, 2, 0], [0, 2, 3]])


def hsv_to_rgb(hsv):
    """util/color.h hsv_to_rgb on the last axis (float32)."""
    h, s, v = (hsv[..., k] for k in range(3))
    h = np.where(h == 1.0, F32(0.0), h) * F32(6.0)
    i = np.floor(h)
    f = h - i
    candidates = np.stack([v, v * (ONE - s * (ONE - f)), v * (ONE - s), v * (ONE - s * f)], axis=-1)
    sextant = np.where((i >= 0.0) & (i <= 4.0), i, F32(5.0)).astype(np.intp)
    rgb = np.take_along_axis(candidates, SEXTANTS[sextant], axis=-1)
    return np.where((s != 0.0)[..., None], rgb, v[..., None]).astype(F32)


def _per_channel(function):
    """A blend written for one channel, on all three."""
    return lambda t, a, b: np.stack([function(t, a[..., k], b[..., k]) for k in range(3)], axis=-1)


def _overlay(t, a, b):
    return np.where(a < 0.5, a * ((ONE - t) + F32(2.0) * t * b),
                    ONE - ((ONE - t) + F32(2.0) * t * (ONE - b)) * (ONE - a))


def _divide(t, a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0.0, (ONE - t) * a + t * a / b, a)


def _dodge(t, a, b):
    tmp = ONE - t * b
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = a / tmp
    return np.where(a == 0.0, a, np.where(tmp <= 0.0, ONE, np.where(ratio > 1.0, ONE, ratio)))


def _burn(t, a, b):
    tmp = (ONE - t) + t * b
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = ONE - (ONE - a) / tmp
    return np.where(tmp <= 0.0, F32(0.0), np.clip(ratio, F32(0.0), ONE))


def _hue(t, a, b):
    hsv2 = rgb_to_hsv(b)
    hsv = rgb_to_hsv(a)
    hsv[..., 0] = hsv2[..., 0]
    return np.where((hsv2[..., 1] != 0.0)[..., None], _interp(a, hsv_to_rgb(hsv), t), a)


def _saturation(t, a, b):
    hsv = rgb_to_hsv(a)
    changed = hsv.copy()
    changed[..., 1] = (ONE - t) * hsv[..., 1] + t * rgb_to_hsv(b)[..., 1]
    return np.where((hsv[..., 1] != 0.0)[..., None], hsv_to_rgb(changed), a)


def _value(t, a, b):
    hsv = rgb_to_hsv(a)
    hsv[..., 2] = (ONE - t) * hsv[..., 2] + t * rgb_to_hsv(b)[..., 2]
    return hsv_to_rgb(hsv)


def _color(t, a, b):
    hsv2 = rgb_to_hsv(b)
    hsv = rgb_to_hsv(a)
    hsv[..., :2] = hsv2[..., :2]
    return np.where((hsv2[..., 1] != 0.0)[..., None], _interp(a, hsv_to_rgb(hsv), t), a)


def _soft_light(t, a, b):
    screen = ONE - (ONE - b) * (ONE - a)
    return (ONE - t) * a + t * ((ONE - a) * b * a + a * screen)


# color_util.h svm_mix, by the Mix node's blend_type: (factor t, colour A, colour B) -> colour.
BLENDS = {
    "MIX": lambda t, a, b: _interp(a, b, t),
    "ADD": lambda t, a, b: _interp(a, a + b, t),
    "MULTIPLY": lambda t, a, b: _interp(a, a * b, t),
    "SCREEN": lambda t, a, b: ONE - ((ONE - t) + t * (ONE - b)) * (ONE - a),
    "OVERLAY": _per_channel(_overlay),
    "SUBTRACT": lambda t, a, b: _interp(a, a - b, t),
    "DIVIDE": _per_channel(_divide),
    "DIFFERENCE": lambda t, a, b: _interp(a, np.abs(a - b), t),
    "EXCLUSION": lambda t, a, b: np.maximum(_interp(a, a + b - F32(2.0) * a * b, t), F32(0.0)),
    "DARKEN": lambda t, a, b: _interp(a, np.minimum(a, b), t),
    "LIGHTEN": lambda t, a, b: _interp(a, np.maximum(a, b), t),
    "DODGE": _per_channel(_dodge),
    "BURN": _per_channel(_burn),
    "HUE": _hue,
    "SATURATION": _saturation,
    "VALUE": _value,
    "COLOR": _color,
    "SOFT_LIGHT": _soft_light,
    "LINEAR_LIGHT": lambda t, a, b: a + t * (F32(2.0) * b - ONE),
}


def _safe_divide(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0.0, a / np.where(b != 0.0, b, ONE), F32(0.0))


def _safe_power(a, b):
    """Cycles' safe_powf: 0 for a negative base with a fractional exponent."""
    a, b = np.broadcast_arrays(np.asarray(a), np.asarray(b))
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        return np.where((a < 0.0) & (b != np.trunc(b)), np.zeros_like(a), np.power(a, b))


# math_util.h svm_math for the Math operations followed: name -> (number of inputs, function).
# The functions take NumPy arrays or scalars.
MATH_OPERATIONS = {
    "ADD": (2, np.add), "SUBTRACT": (2, np.subtract), "MULTIPLY": (2, np.multiply), "DIVIDE": (2, _safe_divide),
    "MULTIPLY_ADD": (3, lambda a, b, c: a * b + c), "POWER": (2, _safe_power),
    "MINIMUM": (2, np.minimum), "MAXIMUM": (2, np.maximum),
    "LESS_THAN": (2, lambda a, b: np.less(a, b).astype(np.result_type(a, b))),
    "GREATER_THAN": (2, lambda a, b: np.greater(a, b).astype(np.result_type(a, b))),
    "ABSOLUTE": (1, np.abs),
}

# math_util.h svm_vector_math for the Vector Math operations followed: name -> (vector inputs, function
# of the vectors and the Scale).
VECTOR_MATH_OPERATIONS = {
    "ADD": (2, lambda a, b, scale: a + b), "SUBTRACT": (2, lambda a, b, scale: a - b),
    "MULTIPLY": (2, lambda a, b, scale: a * b), "DIVIDE": (2, lambda a, b, scale: _safe_divide(a, b)),
    "MULTIPLY_ADD": (3, lambda a, b, c, scale: a * b + c), "SCALE": (1, lambda a, scale: a * scale),
    "MINIMUM": (2, lambda a, b, scale: np.minimum(a, b)), "MAXIMUM": (2, lambda a, b, scale: np.maximum(a, b)),
    "ABSOLUTE": (1, lambda a, scale: np.abs(a)),
}

# How a socket's value becomes the float a Math node takes (convert.h), given Cycles' rgb_to_y: a
# colour by its luminance, a vector by its average.
TO_FLOAT = {
    "RGBA": lambda rgb, rgb_to_y: rgb @ np.asarray(rgb_to_y, F32),
    "VECTOR": lambda rgb, rgb_to_y: (rgb[..., 0] + rgb[..., 1] + rgb[..., 2]) / F32(3.0),
    "VALUE": lambda rgb, rgb_to_y: rgb[..., 0],
}


@dataclass(frozen=True)
class _Operation:
    """One colour node with fixed parameters; ``node`` names it for messages and the light list."""

    node: str = field(default="", compare=False, kw_only=True)

    def parameters(self):
        """The settings that decide the result, as JSON values (the kind first)."""
        return {"kind": KINDS[type(self)], **{f.name: getattr(self, f.name) for f in fields(self) if f.compare}}


@dataclass(frozen=True)
class HueSaturationValue(_Operation):
    """hsv.h: hue turned by Hue - 0.5, saturation times Saturation (clamped to 1), value times Value;
    mixed with the input by Fac and clamped at 0."""

    hue: float
    saturation: float
    value: float
    fac: float

    def apply(self, rgb):
        hsv = rgb_to_hsv(rgb)
        h = hsv[..., 0] + F32(self.hue) + F32(0.5)
        hsv[..., 0] = h - np.floor(h)
        hsv[..., 1] = _saturate(hsv[..., 1] * F32(self.saturation))
        hsv[..., 2] = hsv[..., 2] * F32(self.value)
        fac = F32(self.fac)
        return np.maximum(fac * hsv_to_rgb(hsv) + (ONE - fac) * rgb, F32(0.0))


@dataclass(frozen=True)
class BrightContrast(_Operation):
    """color_util.h svm_brightness_contrast: (1 + contrast) * c + bright - contrast / 2, clamped at 0."""

    bright: float
    contrast: float

    def apply(self, rgb):
        a = ONE + F32(self.contrast)
        b = F32(self.bright) - F32(self.contrast) * F32(0.5)
        return np.maximum(a * rgb + b, F32(0.0))


@dataclass(frozen=True)
class Gamma(_Operation):
    """math_util.h svm_math_gamma_color: positive channels to the power gamma; gamma 0 gives white."""

    gamma: float

    def apply(self, rgb):
        if self.gamma == 0.0:
            return np.ones_like(rgb)
        with np.errstate(over="ignore", divide="ignore"):
            return np.where(rgb > 0.0, np.power(np.maximum(rgb, F32(0.0)), F32(self.gamma)), rgb).astype(F32)


@dataclass(frozen=True)
class Invert(_Operation):
    """invert.h: fac * (1 - c) + (1 - fac) * c, unclamped."""

    fac: float

    def apply(self, rgb):
        fac = F32(self.fac)
        return fac * (ONE - rgb) + (ONE - fac) * rgb


@dataclass(frozen=True)
class RGBCurves(_Operation):
    """ramp.h svm_node_curves: each channel looked up in the table Cycles bakes from the curves
    (blender/util.h curvemapping_color_to_array: len(table) samples of the channel's curve after the
    combined curve, over [min_x, max_x]), linearly between entries, outside it extended along the end
    segments where ``extrapolate``; mixed with the input by Fac. ``table`` holds the rows (r, g, b)."""

    table: tuple
    min_x: float
    max_x: float
    extrapolate: bool
    fac: float

    def parameters(self):
        table = np.asarray(self.table, F32)
        return {**super().parameters(), "table": f"{len(table)} entries, sha256 "
                                                  f"{hashlib.sha256(table.tobytes()).hexdigest()}"}

    def apply(self, rgb):
        table = np.asarray(self.table, F32)
        size = len(table)
        relative = (rgb - F32(self.min_x)) / (F32(self.max_x) - F32(self.min_x))
        looked_up = np.empty_like(rgb)
        for k in range(3):
            column, f = table[:, k], relative[..., k]
            position = _saturate(f) * F32(size - 1)
            index = np.clip(position.astype(np.int64), 0, size - 1)
            t = position - index.astype(F32)
            value = column[index]
            value = np.where(t > 0.0, (ONE - t) * value + t * column[np.minimum(index + 1, size - 1)], value)
            if self.extrapolate:
                below = column[0] + (column[0] - column[1]) * -f * F32(size - 1)
                above = column[-1] + (column[-1] - column[-2]) * (f - ONE) * F32(size - 1)
                value = np.where(f < 0.0, below, np.where(f > 1.0, above, value))
            looked_up[..., k] = value
        fac = F32(self.fac)
        return (ONE - fac) * rgb + fac * looked_up


@dataclass(frozen=True)
class MixColor(_Operation):
    """mix.h svm_node_mix_color (the Mix node on colours; the legacy MixRGB is the same with its factor
    always clamped): the HDRI is input A or B (``image_input``), ``other`` the fixed other colour."""

    blend_type: str
    fac: float
    other: tuple
    image_input: str  # "A" or "B"
    clamp_factor: bool
    clamp_result: bool

    def apply(self, rgb):
        t = F32(min(max(self.fac, 0.0), 1.0) if self.clamp_factor else self.fac)
        other = np.broadcast_to(np.asarray(self.other[:3], F32), rgb.shape)
        a, b = (rgb, other) if self.image_input == "A" else (other, rgb)
        result = BLENDS[self.blend_type](t, a, b).astype(F32)
        return _saturate(result) if self.clamp_result else result


@dataclass(frozen=True)
class VectorMath(_Operation):
    """math_util.h svm_vector_math on the colour as a vector; ``inputs`` holds each vector input's fixed
    value, or None for the one the HDRI comes in through."""

    operation: str
    inputs: tuple
    scale: float

    def apply(self, rgb):
        count, function = VECTOR_MATH_OPERATIONS[self.operation]
        vectors = [rgb if value is None else np.asarray(value, F32) for value in self.inputs[:count]]
        return np.broadcast_to(function(*vectors, F32(self.scale)), rgb.shape).astype(F32)


@dataclass(frozen=True)
class Math(_Operation):
    """math_util.h svm_math on the float the HDRI's colour converts to (``input_type``, the type of the
    socket it comes from: TO_FLOAT); the result is grey. ``inputs`` as for VectorMath. ``rgb_to_y``: the
    luminance weights of the colour management's scene-linear space, which Cycles converts a colour
    with (the Y row of its XYZ matrix: Rec. 709 as Blender 5's configuration computes it is
    (0.212639, 0.715169, 0.072192), Blender 4.2's (0.212674, 0.715152, 0.072175))."""

    operation: str
    inputs: tuple
    use_clamp: bool
    input_type: str  # "RGBA", "VECTOR" or "VALUE"
    rgb_to_y: tuple = REC709_LUMA

    def apply(self, rgb):
        count, function = MATH_OPERATIONS[self.operation]
        value = TO_FLOAT[self.input_type](rgb, self.rgb_to_y)
        arguments = [value if fixed is None else F32(fixed) for fixed in self.inputs[:count]]
        result = np.asarray(function(*arguments), F32)
        if self.use_clamp:
            result = _saturate(result)
        return np.repeat(np.broadcast_to(result, rgb.shape[:-1])[..., None], 3, axis=-1)


KINDS = {HueSaturationValue: "hue_saturation_value", BrightContrast: "brightness_contrast", Gamma: "gamma",
         Invert: "invert", RGBCurves: "rgb_curves", MixColor: "mix_color", VectorMath: "vector_math",
         Math: "math"}


def apply_grading(rgb, grading):
    """``rgb`` (..., 3) through the operations of ``grading``, the one nearest the texture first (float32)."""
    rgb = np.asarray(rgb, F32)
    for operation in grading:
        rgb = operation.apply(rgb)
    return rgb


def grading_key(grading):
    """A string naming ``grading`` exactly, for caches."""
    return repr([operation.parameters() for operation in grading])


def graded_radiance(radiance, grading, name):
    """Validated H x W x 3 radiance through ``grading``, as a new float32 array (the input is kept), in
    bands of rows on all cores. A result that is NaN, infinite or negative anywhere is refused, naming
    ``name`` (the image and its nodes): Cycles lights with negative light by taking it away, which
    no lamp can do."""
    height, width = radiance.shape[:2]
    graded = allocate((height, width, 3), F32, f"{name}: grading a {width}x{height} image")

    def grade(rows):
        band = graded[rows]
        band[...] = apply_grading(radiance[rows], grading)
        return int(np.count_nonzero(~np.isfinite(band).all(axis=2))), int(np.count_nonzero((band < 0.0).any(axis=2)))

    results = in_threads(grade, bands(height, max(1, min(height, height * width // BAND_PIXELS))))
    bad, negative = (sum(counts) for counts in zip(*results))
    if bad:
        raise ProbeError(f"{name}: the colour nodes make {bad} pixel(s) NaN or infinite")
    if negative:
        raise ProbeError(f"{name}: the colour nodes make {negative} of {height * width} pixels negative, and "
                         "negative light cannot be turned into lamps; clamp the result (e.g. Mix's Clamp Result)")
    if not graded.any():
        raise ProbeError(f"{name}: the colour nodes make every pixel black: there is no light to turn into lamps")
    return graded
