"""The core's pictures: the PNG writer (read back by a decoder written here from the PNG
specification), the sRGB transfer curve, and the region overlay of the paper's Figure 1."""

import struct
import zlib

import numpy as np
import pytest

from addon.core.lights import Light, LightSet
from addon.core.overlay import CENTROID_COLOR, EDGE_COLOR, overlay_png_pixels, overlay_rgba, tone_map
from addon.core.png import png_bytes, write_png
from addon.core.srgb import linear_to_srgb, srgb_to_linear


def decode_png(data):
    """(header fields, pixels) of an 8-bit, unfiltered, non-interlaced PNG; every chunk's CRC checked."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    chunks, position = [], 8
    while position < len(data):
        (length,) = struct.unpack(">I", data[position:position + 4])
        kind, body = data[position + 4:position + 8], data[position + 8:position + 8 + length]
        (crc,) = struct.unpack(">I", data[position + 8 + length:position + 12 + length])
        assert crc == zlib.crc32(kind + body), kind
        chunks.append((kind, body))
        position += 12 + length
    assert [kind for kind, _ in chunks] == [b"IHDR", b"IDAT", b"IEND"] and chunks[2][1] == b""
    width, height, depth, color_type, compression, filtering, interlace = struct.unpack(">IIBBBBB", chunks[0][1])
    channels = {2: 3, 6: 4}[color_type]
    rows = np.frombuffer(zlib.decompress(chunks[1][1]), np.uint8).reshape(height, 1 + width * channels)
    assert (rows[:, 0] == 0).all()  # filter type None on every row
    return (width, height, depth, color_type, compression, filtering, interlace), rows[:, 1:].reshape(height, width, channels)


@pytest.mark.parametrize("channels, color_type", [(3, 2), (4, 6)])
def test_png_files_decode_to_their_pixels(tmp_path, channels, color_type):
    pixels = np.random.default_rng(channels).integers(0, 256, (5, 7, channels), dtype=np.uint8)
    header, decoded = decode_png(png_bytes(pixels))
    assert header == (7, 5, 8, color_type, 0, 0, 0)
    np.testing.assert_array_equal(decoded, pixels)
    write_png(tmp_path / "p.png", pixels.astype(np.float64))  # any integer-valued array is taken as bytes
    np.testing.assert_array_equal(decode_png((tmp_path / "p.png").read_bytes())[1], pixels)


def test_srgb_curve_at_worked_points():
    """IEC 61966-2-1: linear = s / 12.92 up to s = 0.04045, ((s + 0.055) / 1.055)^2.4 above;
    0.5 decodes to 0.2140411, 0.05 to 0.0039359, 0.04 to 0.0030960."""
    encoded = np.array([0.0, 0.04, 0.04045, 0.05, 0.5, 1.0])
    linear = srgb_to_linear(encoded)
    assert linear.dtype == np.float32
    np.testing.assert_allclose(linear, [0.0, 0.0030960, 0.04045 / 12.92, 0.0039359, 0.2140411, 1.0], rtol=2e-5)
    np.testing.assert_allclose(linear_to_srgb(np.array([0.0, 0.0030960, 0.0039359, 0.2140411, 1.0])),
                               [0.0, 0.04, 0.05, 0.5, 1.0], rtol=2e-5)
    assert linear_to_srgb(np.array([0.0031])) == pytest.approx(12.92 * 0.0031)
    assert linear_to_srgb(np.array([0.0032])) == pytest.approx(0.0413234, rel=1e-5)  # 1.055 x^(1/2.4) - 0.055


def test_tone_map_puts_the_spheres_mean_at_0_18():
    """Exposure makes the solid-angle-weighted mean luminance 0.18, then x / (1 + x) and a 1/2.2 gamma.
    A 4 x 8 probe lit only in its top row: rows weigh sin(pi (i + 1/2) / 4) = 0.3827, 0.9239, 0.9239,
    0.3827, so the mean is 0.3827 / 2.6131 = 0.14645, the exposure 1.2291 and the top row
    (1.2291 / 2.2291)^(1/2.2) = 0.76293; the other rows stay black."""
    radiance = np.zeros((4, 8, 3), np.float32)
    radiance[0] = 1.0
    picture = tone_map(radiance)
    np.testing.assert_allclose(picture[0], 0.76293, rtol=1e-5)
    assert (picture[1:] == 0.0).all()
    np.testing.assert_allclose(tone_map(np.full((2, 4, 3), 7.0, np.float32)), (0.18 / 1.18) ** (1 / 2.2), rtol=1e-5)
    assert (tone_map(np.zeros((2, 4, 3), np.float32)) == 0.0).all()


def light(region, centroid):
    return Light(direction=(1.0, 0.0, 0.0), rgb=(1.0, 1.0, 1.0), strength=1.0, color=(1.0, 1.0, 1.0),
                 solid_angle=1.0, angle=1.0, region=region, centroid_px=centroid, spread_angle=1.0)


def expected_overlay(background, rectangles, centroids):
    """The picture drawn by hand: each rectangle's outline (inclusive pixel bounds), then a
    5-pixel cross at each centroid, clipped to the picture."""
    image = np.ones(background.shape[:2] + (4,), np.float32)
    image[..., :3] = background
    height, width = image.shape[:2]
    for left, top, right, bottom in rectangles:
        for y in range(top, bottom + 1):
            image[y, left, :3] = image[y, right, :3] = EDGE_COLOR
        for x in range(left, right + 1):
            image[top, x, :3] = image[bottom, x, :3] = EDGE_COLOR
    for column, row in centroids:
        for offset in range(-2, 3):
            if 0 <= row + offset < height:
                image[row + offset, column, :3] = CENTROID_COLOR
            if 0 <= column + offset < width:
                image[row, column + offset, :3] = CENTROID_COLOR
    return image


def light_set_of(width, height, *lights):
    return LightSet(lights=list(lights), width=width, height=height, method="median-cut", strength_scale=1.0,
                    rotation_euler_deg=(0.0, 0.0, 0.0))


def test_overlay_outlines_each_region_and_marks_its_centroid():
    radiance = np.random.default_rng(8).random((8, 16, 3)).astype(np.float32)
    light_set = light_set_of(16, 8, light((0, 0, 8, 8), (1.5, 2.5)), light((8, 0, 16, 1), (12.25, 0.5)),
                             light((8, 1, 13, 5), (10.5, 3.5)), light((13, 1, 16, 5), (15.5, 4.5)),
                             light((8, 5, 16, 8), (15.5, 7.5)))
    expected = expected_overlay(tone_map(radiance), [(0, 0, 7, 7), (8, 0, 15, 0), (8, 1, 12, 4), (13, 1, 15, 4),
                                                     (8, 5, 15, 7)], [(1, 2), (12, 0), (10, 3), (15, 4), (15, 7)])
    np.testing.assert_array_equal(overlay_rgba(radiance, light_set), expected)
    png_pixels = overlay_png_pixels(radiance, light_set)
    assert png_pixels.dtype == np.uint8
    np.testing.assert_array_equal(png_pixels, np.round(expected[..., :3] * 255.0).astype(np.uint8))


@pytest.mark.parametrize("height, width, factor", [(10, 4100, 3), (4, 4096, 2)])
def test_wide_probes_are_box_downsampled_by_a_whole_factor(height, width, factor):
    """ceil(W / 2048) is the factor: 4100 pixels wide is 3 (3 x 3 boxes, 1366 columns; the two columns
    and the row left over are dropped), 4096 is 2. Bounds and centroids are divided by the factor and
    rounded, and clipped to the picture: a region in the last pixel lands on the last row and column."""
    radiance = np.random.default_rng(9).random((height, width, 3)).astype(np.float32)
    rows, columns = height // factor, width // factor
    light_set = light_set_of(width, height, light((0, 0, width - 1, height - 1), (1000.5, 1.5)),
                             light((width - 1, height - 1, width, height), (width - 0.5, height - 0.5)))
    boxes = radiance[:rows * factor, :columns * factor].reshape(rows, factor, columns, factor, 3).mean(axis=(1, 3))
    last = (columns - 1, rows - 1)
    outline = (0, 0, min(round((width - 1) / factor), columns) - 1, min(round((height - 1) / factor), rows) - 1)
    expected = expected_overlay(tone_map(boxes), [outline, last * 2], [(round(1000 / factor), round(1 / factor)), last])
    np.testing.assert_allclose(overlay_rgba(radiance, light_set), expected, rtol=1e-6, atol=1e-6)
