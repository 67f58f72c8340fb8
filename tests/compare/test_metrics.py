import subprocess
import sys

import numpy as np
import pytest

from addon.comparison.imaging import colormap, display_exposure, error_image, tone_map
from addon.comparison import metrics
from addon.comparison.metrics import error_metrics

from tests.conftest import REPO

rng = np.random.default_rng(7)
REFERENCE = rng.uniform(0.1, 2.0, size=(12, 20, 3))


def test_identical_images_have_no_error():
    metrics = error_metrics(REFERENCE, REFERENCE)
    assert metrics.pop("flip") in (None, 0.0)
    assert metrics == {"rmse": 0.0, "rel_mse": 0.0, "rel_mse_trimmed": 0.0, "mean_bias": [0.0, 0.0, 0.0]}


def test_flip_is_measured_where_flip_evaluator_is_installed(monkeypatch):
    pytest.importorskip("flip_evaluator")
    noisy = REFERENCE * rng.uniform(0.5, 1.5, size=REFERENCE.shape)
    assert 0.0 < error_metrics(noisy, REFERENCE)["flip"] < 1.0
    monkeypatch.setattr(metrics, "flip_evaluator", None)
    assert error_metrics(noisy, REFERENCE)["flip"] is None


def test_a_black_reference_leaves_flip_out_instead_of_ending_the_process():
    """HDR-FLIP ends the whole process (exit 255, "Start exposure must be smaller than stop exposure!") on a
    reference whose peak luminance is below float32's epsilon; the pictures of a black probe must still be made."""
    pytest.importorskip("flip_evaluator")
    script = ("import numpy as np; from addon.comparison.metrics import error_metrics; "
              "black = np.zeros((8, 16, 3)); dim = black.copy(); dim[2, 3] = 1e-7; "
              "print([error_metrics(black + 0.5, reference)['flip'] for reference in (black, dim)])")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip() == "[None, None]"


def test_flip_says_why_it_is_left_out(monkeypatch):
    pytest.importorskip("flip_evaluator")
    dim = np.zeros((8, 16, 3))
    dim[2, 3] = 1e-6  # a peak above float32's epsilon: HDR-FLIP can set its exposures
    assert metrics.flip_left_out(dim) is None and error_metrics(dim * 0.5, dim)["flip"] > 0.0
    assert metrics.flip_left_out(np.zeros((8, 16, 3))) == "the reference is black"
    monkeypatch.setattr(metrics, "flip_evaluator", None)
    assert metrics.flip_left_out(REFERENCE) == "flip-evaluator is not installed"


def test_bias_is_the_relative_change_of_each_channel_mean():
    image = REFERENCE * np.array([2.0, 1.0, 0.5])
    assert error_metrics(image, REFERENCE)["mean_bias"] == pytest.approx([1.0, 0.0, -0.5])


def test_rmse_is_in_radiance_units_and_rel_mse_does_not_depend_on_brightness():
    noisy = REFERENCE + rng.normal(0.0, 0.1, size=REFERENCE.shape)
    plain, brighter = error_metrics(noisy, REFERENCE), error_metrics(10 * noisy, 10 * REFERENCE)
    assert brighter["rmse"] == pytest.approx(10 * plain["rmse"])
    assert brighter["rel_mse"] == pytest.approx(plain["rel_mse"])
    assert plain["rmse"] == pytest.approx(0.1, rel=0.1)


def test_the_trimmed_rel_mse_leaves_out_a_single_glint():
    reference = np.ones((40, 50, 3))
    image = reference * 1.1
    image[7, 9] = 1000.0  # one pixel of 2000: 0.1 % rounds up to 2 pixels left out
    metrics = error_metrics(image, reference)
    assert metrics["rel_mse"] > 400
    assert metrics["rel_mse_trimmed"] == pytest.approx(0.01 / 1.01)


def test_rel_mse_stays_finite_on_black_pixels():
    reference = REFERENCE.copy()
    reference[:4] = 0.0
    assert np.isfinite(error_metrics(reference + 0.01, reference)["rel_mse"])


def test_images_of_different_sizes_are_refused():
    with pytest.raises(ValueError, match="differ in size"):
        error_metrics(REFERENCE[:-1], REFERENCE)


def test_error_image_is_dark_where_right_and_bright_where_wrong():
    image = REFERENCE.copy()
    image[:, 10:] *= 2.0  # right half 100 % too bright
    picture = error_image(image, REFERENCE)
    assert picture.shape == (12, 20, 3) and picture.dtype == np.uint8
    assert (picture[:, :10] == np.round(colormap(0.0) * 255)).all()
    assert picture[:, 10:].astype(int).sum() > 3 * picture[:, :10].astype(int).sum()


def test_one_exposure_puts_the_median_at_mid_grey():
    """The median luminance is scaled to 0.3 linear, which sRGB encodes as 1.055 * 0.3^(1/2.4) - 0.055
    = 0.58379, 148.87 of 255: a grey pixel at the median comes out 149, one 1 % brighter 150."""
    exposure = display_exposure(REFERENCE)
    median = np.median(REFERENCE @ np.array([0.2126, 0.7152, 0.0722]))
    assert exposure * median == pytest.approx(0.3, rel=1e-6)
    assert tone_map(np.full((1, 1, 3), median), exposure).tolist() == [[[149, 149, 149]]]
    assert tone_map(np.full((1, 1, 3), 1.01 * median), exposure).tolist() == [[[150, 150, 150]]]
    assert tone_map(np.full((1, 1, 3), 1e6), exposure).tolist() == [[[255, 255, 255]]]


def test_the_srgb_encoding_inverts_the_cores_decoding():
    from addon.core.srgb import linear_to_srgb, srgb_to_linear

    encoded = np.linspace(0.0, 1.0, 101)
    assert linear_to_srgb(srgb_to_linear(encoded).astype(np.float64)) == pytest.approx(encoded, abs=1e-6)
