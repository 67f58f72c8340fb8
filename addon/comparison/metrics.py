"""How far a render is from its reference, in pure NumPy.

All images are linear H x W x 3 float arrays of the same shape, row 0 at the top.

- ``rmse``: root mean square difference over every pixel and channel, in the render's
  radiance units; comparable between methods of one probe, not between probes.
- ``rel_mse``: the per-pixel relative MSE of the rendering literature,
  mean((x - r)^2 / (r^2 + eps)), with eps = 0.01 * mean(r)^2 so that it does not blow up on
  black pixels and does not change when the probe is made brighter or darker.
- ``rel_mse_trimmed``: the same without the 0.1 % of pixels with the largest error. A delta
  sun seen in the clear coat is a glint of one pixel hundreds of times brighter than the sky
  it stands for; such pixels (and fireflies) can decide ``rel_mse`` alone, and the gap
  between the two says how much of the error they are.
- ``mean_bias``: per channel, (mean(x) - mean(r)) / mean(r): the energy a method gains or
  loses overall, which noise averages away and which lamps get wrong only through their
  placement and shadows.

- ``flip``: mean HDR-FLIP (NVIDIA's perceptual difference of HDR images, 0 = alike, 1 = as
  different as can be), where the ``flip-evaluator`` package is installed and the reference is
  not black (flip_left_out); None otherwise.
  SSIM is left out: it needs a second imaging library and says less than FLIP about HDR.
"""

import numpy as np

from ..core.color import luminance

try:
    import flip_evaluator
except ImportError:  # optional: the other measures do not need it
    flip_evaluator = None

REL_MSE_EPSILON = 0.01
TRIMMED_FRACTION = 0.001
# HDR-FLIP takes its exposures from the reference's peak and median luminance, the median raised to float32's
# epsilon, and ends the whole process (exit(-1)) when the peak is below that: it needs a peak above it.
FLIP_LEAST_PEAK = 2 * float(np.finfo(np.float32).eps)


def error_metrics(image, reference):
    """{"rmse", "rel_mse", "rel_mse_trimmed", "mean_bias", "flip"} of ``image`` against ``reference``."""
    image = np.asarray(image, np.float64)
    reference = np.asarray(reference, np.float64)
    if image.shape != reference.shape:
        raise ValueError(f"image {image.shape} and reference {reference.shape} differ in size")
    difference = image - reference
    squared = difference * difference
    mean_reference = reference.mean(axis=(0, 1))
    epsilon = REL_MSE_EPSILON * float(reference.mean()) ** 2
    if epsilon > 0:
        per_pixel = (squared / (reference * reference + epsilon)).mean(axis=2).ravel()
    else:  # a black reference: no relative error can be defined, call it none
        per_pixel = np.zeros(1)
    kept = per_pixel.size - int(np.ceil(TRIMMED_FRACTION * per_pixel.size))
    with np.errstate(divide="ignore", invalid="ignore"):
        bias = np.where(mean_reference > 0, difference.mean(axis=(0, 1)) / mean_reference, 0.0)
    return {"rmse": float(np.sqrt(squared.mean())), "rel_mse": float(per_pixel.mean()),
            "rel_mse_trimmed": float(np.partition(per_pixel, kept - 1)[:kept].mean()) if kept else 0.0,
            "mean_bias": [float(b) for b in bias], "flip": hdr_flip(image, reference)}


def flip_left_out(reference):
    """Why HDR-FLIP cannot measure against ``reference`` ("flip-evaluator is not installed", "the reference is
    black"), or None when it can."""
    if flip_evaluator is None:
        return "flip-evaluator is not installed"
    if not float(luminance(np.asarray(reference)).max()) > FLIP_LEAST_PEAK:
        return "the reference is black"
    return None


def hdr_flip(image, reference):
    """Mean HDR-FLIP of ``image`` against ``reference``, or None where flip_left_out says why not."""
    if flip_left_out(reference):
        return None
    _, mean, _ = flip_evaluator.evaluate(np.ascontiguousarray(reference, np.float32),
                                         np.ascontiguousarray(image, np.float32), "HDR", applyMagma=False)
    return float(mean)
