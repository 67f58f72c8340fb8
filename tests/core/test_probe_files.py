import hashlib
import os
import signal
import sys
import time
import warnings

import numpy as np
import OpenEXR
import pytest

from addon.core import probe
from addon.core.probe import ProbeError, prepare_radiance
from addon.core.probe_file import file_sha256, read_probe_pixels


def write_exr(path, channels, tiled=False):
    header = {"compression": OpenEXR.ZIP_COMPRESSION,
              "type": OpenEXR.tiledimage if tiled else OpenEXR.scanlineimage}
    if tiled:
        tiles = OpenEXR.TileDescription()
        tiles.xSize, tiles.ySize, tiles.mode = 16, 16, OpenEXR.ONE_LEVEL
        header["tiles"] = tiles
    with OpenEXR.File(header, channels) as exr:
        exr.write(str(path))


def gradient(height, width, dtype):
    rows = np.arange(height, dtype=np.float64)[:, None, None]
    columns = np.arange(width, dtype=np.float64)[None, :, None]
    return (rows * 100 + columns + np.array([0.25, 0.5, 0.75])).astype(dtype)


@pytest.mark.parametrize("dtype", [np.float16, np.float32])
@pytest.mark.parametrize("layout", ["RGB", "RGBA", "Y", "tiled"])
def test_exr_layouts_read_top_row_first(tmp_path, dtype, layout):
    pixels = gradient(8, 16, np.float32).astype(dtype)
    path = tmp_path / "probe.exr"
    if layout == "Y":
        write_exr(path, {"Y": pixels[:, :, 0].copy()})
        expected = np.repeat(pixels[:, :, :1], 3, axis=2)
    elif layout == "RGBA":
        write_exr(path, {"RGBA": np.concatenate([pixels, np.ones_like(pixels[:, :, :1])], axis=2)})
        expected = pixels
    else:
        write_exr(path, {"RGB": pixels}, tiled=layout == "tiled")
        expected = pixels
    pixels_read = read_probe_pixels(path)
    assert pixels_read.shape == ((8, 16) if layout == "Y" else (8, 16, 3))  # luminance alone: H x W
    radiance = prepare_radiance(pixels_read)
    assert radiance.dtype == np.float32 and radiance.shape == (8, 16, 3)
    assert np.array_equal(radiance, expected.astype(np.float32))


def test_an_exr_data_window_away_from_the_origin_is_read_whole(tmp_path):
    """Pixels (2, 3) to (9, 6) of a 12 x 10 display window: the 8 x 4 pixels stored, nothing else."""
    pixels = gradient(4, 8, np.float32)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              "dataWindow": (np.array([2, 3], np.int32), np.array([9, 6], np.int32)),
              "displayWindow": (np.array([0, 0], np.int32), np.array([11, 9], np.int32))}
    with OpenEXR.File(header, {"RGB": pixels}) as exr:
        exr.write(str(tmp_path / "window.exr"))
    np.testing.assert_array_equal(read_probe_pixels(tmp_path / "window.exr"), pixels)


def test_exr_is_decoded_on_as_many_threads_as_the_core_may_use(tmp_path, thread_limit):
    path = tmp_path / "a.exr"
    write_exr(path, {"RGB": np.ones((4, 8, 3), np.float32)})
    for count in (3, 1):
        thread_limit(count)
        read_probe_pixels(path)
        assert OpenEXR.global_thread_count() == count


def test_running_out_of_memory_while_decoding_an_exr_is_one_line(tmp_path, monkeypatch):
    """The image was allocated but the library could not get memory for a band: the message names
    the file and the image's 2048 * 1024 * 3 * 4 bytes = 0.0234 GiB."""
    path = tmp_path / "big.exr"
    write_exr(path, {"RGB": np.ones((1024, 2048, 3), np.float32)})
    real = OpenEXR.InputFile

    class BandsOutOfMemory:
        def __init__(self, name):
            self.exr = real(name)

        def header(self):
            return self.exr.header()

        def channels(self, *arguments):
            raise MemoryError

        def close(self):
            self.exr.close()

    monkeypatch.setattr(OpenEXR, "InputFile", BandsOutOfMemory)
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == (f"{path}: a 2048x1024 EXR needs 0.02 GiB of memory, more than is free; "
                                "use a smaller image or free memory")


def test_tiled_mipmapped_exr_reads_level_zero(shared_probe):
    pixels = read_probe_pixels(shared_probe("angular/uffizi_latlong_env-128_oiio-maketx-ref.exr"))
    assert pixels.shape == (64, 128, 3) and pixels.min() < 0
    radiance = prepare_radiance(pixels)
    assert radiance.min() == 0.0  # negative ringing clamped


def test_angular_map_is_refused_as_not_lat_long(shared_probe):
    path = shared_probe("angular/uffizi_probe-128.exr")
    with pytest.raises(ProbeError, match="128x128 is not a 2:1 lat-long"):
        prepare_radiance(read_probe_pixels(path), name=path)
    assert prepare_radiance(read_probe_pixels(path), force_aspect=True).shape == (128, 128, 3)


def write_flat_rgbe(path, rgbe, orientation=b"-Y"):
    height, width = rgbe.shape[:2]
    with open(path, "wb") as handle:
        handle.write(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n" + orientation + b" %d +X %d\n" % (height, width))
        handle.write(rgbe.astype(np.uint8).tobytes())


def test_flat_radiance_file_decodes_like_blender(tmp_path):
    rgbe = np.zeros((2, 4, 4), np.uint8)
    rgbe[0, 0] = (128, 64, 255, 129)  # m * 2^(129 - 136)
    rgbe[1, 3] = (10, 20, 30, 0)  # exponent 0 is black
    write_flat_rgbe(tmp_path / "a.hdr", rgbe)
    pixels = read_probe_pixels(tmp_path / "a.hdr")
    assert np.array_equal(pixels[0, 0], np.array([128, 64, 255], np.float32) / 128)
    assert (pixels[1, 3] == 0).all()
    write_flat_rgbe(tmp_path / "b.hdr", rgbe, orientation=b"+Y")  # stored bottom row first
    assert np.array_equal(read_probe_pixels(tmp_path / "b.hdr"), pixels[::-1])



def test_pixel_bytes_that_spell_a_header_line_are_read_as_pixels(tmp_path):
    """The header ends at its first blank line: pixel bytes that happen to read as a blank line and
    a FORMAT line are pixels, decoded as m 2^(e - 136) (a flat file: 4 pixels are too few for
    run-length rows, and no byte is 1, so no pixel is an old-style repeat)."""
    rgbe = np.frombuffer(b"\n\nFORMAT=bad\n\n\n\n", np.uint8).reshape(1, 4, 4)
    path = tmp_path / "spelled.hdr"
    write_flat_rgbe(path, rgbe)
    mantissas, exponents = rgbe[0, :, :3].astype(np.float64), rgbe[0, :, 3].astype(np.float64)
    expected = mantissas * 2.0 ** (exponents - 136.0)[:, None]
    np.testing.assert_array_equal(read_probe_pixels(path)[0], expected.astype(np.float32))


def test_transposed_radiance_resolution_lines_are_refused(tmp_path):
    path = tmp_path / "columns.hdr"
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n+X 4 -Y 2\n" + bytes(32))  # stored column by column
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == f"{path}: unsupported Radiance resolution line (only ±Y H ±X W)"


def test_radiance_files_are_read_without_openimageio(tmp_path, monkeypatch):
    """The command line reads .hdr with NumPy alone, as the add-on must inside Blender, which has no
    OpenImageIO: 128 * 2^(129 - 136) = 1."""
    path = tmp_path / "a.hdr"
    write_flat_rgbe(path, np.full((2, 4, 4), (128, 128, 128, 129), np.uint8))
    monkeypatch.setitem(sys.modules, "OpenImageIO", None)  # as where the package is not installed
    np.testing.assert_array_equal(read_probe_pixels(path), np.ones((2, 4, 3), np.float32))


@pytest.mark.parametrize("kind", ["image", "EXR"])
def test_a_declared_size_beyond_free_memory_is_refused_before_reading(tmp_path, monkeypatch, kind):
    """A 4 x 2 RGB float32 image needs 4 * 2 * 3 * 4 = 96 bytes: refused with one byte less free,
    read with exactly that much."""
    path = tmp_path / ("a.hdr" if kind == "image" else "a.exr")
    if kind == "image":
        write_flat_rgbe(path, np.full((2, 4, 4), (128, 128, 128, 129), np.uint8))  # 128 * 2^(129 - 136) = 1
    else:
        write_exr(path, {"RGB": np.ones((2, 4, 3), np.float32)})
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: 95)
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == (f"{path}: a 4x2 {kind} needs 0.00 GiB of memory, more than is free; "
                                "use a smaller image or free memory")
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: 96)
    assert (read_probe_pixels(path) == 1.0).all()

@pytest.mark.parametrize("name", ["probulator/grace.hdr", "debevec_latlong/stpeters_probe_latlong.hdr"])
def test_run_length_radiance_file_matches_blenders_loader(shared_probe, name):
    bpy = pytest.importorskip("bpy")
    path = shared_probe(name)
    image = bpy.data.images.load(path)
    try:
        flat = np.empty(image.size[0] * image.size[1] * 4, np.float32)
        image.pixels.foreach_get(flat)
        from_blender = flat.reshape(image.size[1], image.size[0], 4)[::-1, :, :3]
    finally:
        bpy.data.images.remove(image)
    assert np.array_equal(read_probe_pixels(path), from_blender)


def test_every_exponent_decodes_like_blenders_loader(tmp_path):
    """A run-length file holding every exponent 0..255 with random mantissas, read by the reader and by
    Blender: the same float32 bits everywhere (both are one float32 step off m 2^(e - 136) at a few
    exponents, tests/core/test_rgbe.py)."""
    bpy = pytest.importorskip("bpy")
    from tests.core.test_rgbe import write_radiance

    rgbe = np.random.default_rng(0).integers(0, 256, (16, 256, 4), dtype=np.uint8)
    rgbe[..., 3] = np.arange(256)[None, :]
    path = write_radiance(tmp_path / "exponents.hdr", rgbe)
    image = bpy.data.images.load(str(path))
    try:
        flat = np.empty(image.size[0] * image.size[1] * 4, np.float32)
        image.pixels.foreach_get(flat)
        from_blender = flat.reshape(image.size[1], image.size[0], 4)[::-1, :, :3]
    finally:
        bpy.data.images.remove(image)
    np.testing.assert_array_equal(read_probe_pixels(path), from_blender)


@pytest.mark.filterwarnings("error")  # and nothing but the one line: no NumPy warning about inf - inf
def test_bad_pixels_are_counted_and_refused():
    """Pixels, not values: a pixel NaN or infinite in several channels counts once; bad pixels
    in one row and in different rows all count."""
    pixels = np.ones((4, 8, 3), np.float32)
    pixels[0, 0, 1] = np.nan
    pixels[2, 3] = np.inf
    pixels[2, 6, :2] = -np.inf, np.nan
    with pytest.raises(ProbeError) as error:
        prepare_radiance(pixels, name="sky")
    assert str(error.value) == "sky: 3 pixel(s) are NaN or infinite"


def test_a_float32_rgb_image_is_cleaned_in_place_and_any_other_is_copied():
    """As documented: a C-contiguous float32 RGB array is cleaned where it is, its negatives set to 0;
    float64, RGBA and strided arrays come back as new float32 arrays and are left as they were."""
    float32 = np.full((4, 8, 3), 2.0, np.float32)
    float32[1, 2] = -1.0
    assert np.shares_memory(prepare_radiance(float32), float32)
    assert float32.min() == 0.0 and float32[1, 2].tolist() == [0.0, 0.0, 0.0]
    expected = np.full((4, 8, 3), 2.0, np.float32)
    expected[1, 2] = 0.0
    float64 = np.where(expected == 0.0, -1.0, expected).astype(np.float64)
    rgba = np.concatenate([float64, np.ones((4, 8, 1))], axis=2).astype(np.float32)
    strided = np.repeat(float64.astype(np.float32), 2, axis=1)[:, ::2]
    for pixels in (float64, rgba, strided):
        before = pixels.copy()
        radiance = prepare_radiance(pixels)
        assert radiance.dtype == np.float32 and radiance.flags.c_contiguous
        assert not np.shares_memory(radiance, pixels)
        np.testing.assert_array_equal(radiance, expected)
        np.testing.assert_array_equal(pixels, before)


def test_any_light_at_all_is_enough_however_dim_and_however_much_ringing_outweighs_it():
    """One pixel of 0.001 in a sky of -1 (negative ringing): the sum is negative, yet there is
    light, and the negatives are clamped to 0."""
    pixels = np.full((4, 8, 3), -1.0)
    pixels[3, 7] = 0.001
    radiance = prepare_radiance(pixels)
    expected = np.zeros((4, 8, 3), np.float32)
    expected[3, 7] = np.float32(0.001)
    np.testing.assert_array_equal(radiance, expected)


def test_a_large_image_is_cleaned_band_by_band_like_a_small_one():
    """544 x 1088 = 9.03 * BAND_PIXELS pixels (more bands than the 8 threads the core uses at most),
    converted from float64: every pixel as NumPy's own clamp and cast give it, and a NaN in the
    last band found."""
    values = np.random.default_rng(5).normal(size=(544, 1088, 3))
    np.testing.assert_array_equal(prepare_radiance(values), np.maximum(values, 0.0).astype(np.float32))
    values[543, 1087, 2] = np.nan
    with pytest.raises(ProbeError, match="^probe: 1 pixel\\(s\\) are NaN or infinite$"):
        prepare_radiance(values)


def test_an_image_too_large_for_free_memory_is_refused_before_converting(monkeypatch):
    """A float64 image is converted into a new 8 x 4 x 3 float32 array of 384 bytes: refused with 383 free."""
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: 383)
    with pytest.raises(ProbeError) as error:
        prepare_radiance(np.ones((4, 8, 3)), name="sky")
    assert str(error.value) == ("sky: a 8x4 image needs 0.00 GiB of memory, more than is free; "
                                "use a smaller image or free memory")
    monkeypatch.setattr(probe, "free_memory_bytes", lambda: 384)
    assert (prepare_radiance(np.ones((4, 8, 3))) == 1.0).all()


@pytest.mark.parametrize("content, message", [
    (b"", "not an OpenEXR or Radiance"),
    (b"P6 hello", "not an OpenEXR or Radiance"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 2 +X 4\n", "unsupported Radiance format"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 2 +X 4\n\x01", "truncated or corrupt"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 32000 +X 2000000\n", "a 2000000x32000 image needs 715.26 GiB"),
    (b"v/1\x01garbage", "not a readable EXR file"),
])
def test_broken_files_give_one_clear_error(tmp_path, capfd, content, message):
    path = tmp_path / "broken.img"
    path.write_bytes(content)
    with pytest.raises(ProbeError, match=message):
        read_probe_pixels(path)
    assert capfd.readouterr() == ("", "")


def test_truncated_files_say_so_and_print_nothing(tmp_path, capfd):
    from tests.core.test_rgbe import write_radiance

    pixels = np.ones((64, 128, 3), np.float16) * np.linspace(0, 4, 128, dtype=np.float16)[None, :, None]
    write_exr(tmp_path / "whole.exr", {"RGB": pixels})
    whole = (tmp_path / "whole.exr").read_bytes()
    (tmp_path / "cut.exr").write_bytes(whole[:len(whole) * 2 // 3])
    rgbe = np.random.default_rng(4).integers(0, 256, (64, 128, 4), dtype=np.uint8)
    hdr = write_radiance(tmp_path / "whole.hdr", rgbe).read_bytes()
    (tmp_path / "cut.hdr").write_bytes(hdr[:len(hdr) // 2])
    with pytest.raises(ProbeError) as refused:
        read_probe_pixels(tmp_path / "cut.exr")
    assert str(refused.value) == (f"{tmp_path / 'cut.exr'}: the EXR file is truncated or corrupt "
                                  "(its pixels cannot be decoded)")
    with pytest.raises(ProbeError, match=r": the Radiance file is truncated or corrupt \(.+\)$") as refused:
        read_probe_pixels(tmp_path / "cut.hdr")
    assert "\n" not in str(refused.value)
    assert capfd.readouterr() == ("", "")


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(ProbeError, match="no such file"):
        read_probe_pixels(tmp_path / "nope.exr")
    with pytest.raises(ProbeError, match="is a folder, not an image file"):
        read_probe_pixels(tmp_path)
    (tmp_path / "a.exr").write_bytes(b"v/1\x01")
    through_a_file = tmp_path / "a.exr" / "b.exr"
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(through_a_file)
    assert str(error.value) == f"{through_a_file}: cannot be read (Not a directory)"




@pytest.mark.parametrize("pixels, message", [
    (np.ones((4, 8, 2)), "sky: expected an H x W image with 1, 3 or 4 channels, got shape (4, 8, 2)"),
    (np.ones((4, 8, 5)), "sky: expected an H x W image with 1, 3 or 4 channels, got shape (4, 8, 5)"),
    (np.ones((0, 8, 3)), "sky: expected an H x W image with 1, 3 or 4 channels, got shape (0, 8, 3)"),
    (np.ones((4, 8, 3, 1)), "sky: expected an H x W image with 1, 3 or 4 channels, got shape (4, 8, 3, 1)"),
    (np.ones((4, 6, 3)), "sky: 6x4 is not a 2:1 lat-long (equirectangular) image; pass --force-aspect to use it anyway"),
    (-np.ones((4, 8, 3)), "sky: every pixel is black (0 or negative): there is no light to turn into lights"),
])
def test_unusable_pixels_are_refused_with_the_whole_message(pixels, message):
    with pytest.raises(ProbeError) as error:
        prepare_radiance(pixels, name="sky")
    assert str(error.value) == message


def test_the_probe_is_named_in_messages():
    with pytest.raises(ProbeError) as error:
        prepare_radiance(np.zeros((2, 4, 3)))
    assert str(error.value).startswith("probe: every pixel is black")


def test_channels_are_taken_as_documented():
    grey = np.arange(2.0, 4.0, 0.25).reshape(2, 4)
    np.testing.assert_array_equal(prepare_radiance(grey), np.repeat(grey[:, :, None], 3, axis=2))  # 2-D: grey
    rgba = np.random.default_rng(2).random((1, 2, 4)) - 0.25
    radiance = prepare_radiance(rgba)
    assert radiance.shape == (1, 2, 3) and radiance.dtype == np.float32  # one row is enough
    np.testing.assert_array_equal(radiance, np.maximum(rgba[:, :, :3], 0.0).astype(np.float32))  # alpha dropped
    assert prepare_radiance(np.ones((3, 5, 3)), force_aspect=True).shape == (3, 5, 3)


def test_exr_without_colour_or_missing_openexr_is_explained(tmp_path, monkeypatch):
    path = tmp_path / "depth.exr"
    write_exr(path, {"Z": np.ones((4, 8), np.float32), "A": np.ones((4, 8), np.float32)})
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == f"{path}: EXR has no RGB or Y channels (found A, Z)"
    rgba = tmp_path / "rgba.exr"
    write_exr(rgba, {"RGBA": np.ones((4, 8, 4), np.float32)})
    assert read_probe_pixels(rgba).shape == (4, 8, 3)
    monkeypatch.setitem(sys.modules, "OpenEXR", None)  # as where the package is not installed
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(rgba)
    assert str(error.value) == f"{rgba}: reading EXR needs the OpenEXR package (pip install OpenEXR)"



@pytest.mark.skipif(not hasattr(os, "fork"), reason="no fork() on this system")
@pytest.mark.parametrize("threads", [1, 2])
def test_a_forked_child_reads_exr_after_its_parent_did(tmp_path, thread_limit, threads):
    """A child forked after its parent read an EXR (as a multiprocessing or mutmut worker is) reads
    EXRs too, instead of waiting forever on the parent's OpenEXR threads, which it does not have
    (or crashing, where the child itself drops that pool) - with one decoding thread or several."""
    path = tmp_path / "a.exr"
    write_exr(path, {"RGB": np.full((300, 40, 3), 2.0, np.float32)})  # two bands of rows
    thread_limit(threads)
    assert (read_probe_pixels(path) == 2.0).all()
    assert_forked_child_reads(path)


def assert_forked_child_reads(path):
    """Fork; the child reads ``path`` (all 2.0) within 30 s, and so does the parent after it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # "this process is multi-threaded"
        child = os.fork()
    if child == 0:
        signal.alarm(60)  # a child that hangs ends itself, even where nothing is left to kill it
        try:
            os._exit(0 if (read_probe_pixels(path) == 2.0).all() else 1)
        finally:
            os._exit(2)
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        finished, status = os.waitpid(child, os.WNOHANG)
        if finished:
            assert os.waitstatus_to_exitcode(status) == 0
            assert (read_probe_pixels(path) == 2.0).all()  # and the parent still reads, on a new pool
            return
        time.sleep(0.05)
    os.kill(child, signal.SIGKILL)
    os.waitpid(child, 0)
    pytest.fail("the forked child was still reading a 300 x 40 EXR after 30 s")


def test_file_sha256_reads_the_whole_file_in_chunks(tmp_path):
    data = np.random.default_rng(3).integers(0, 256, 3 * (1 << 20) + 17, dtype=np.uint8).tobytes()
    (tmp_path / "big.bin").write_bytes(data)
    assert file_sha256(tmp_path / "big.bin") == hashlib.sha256(data).hexdigest()


@pytest.mark.parametrize("interleave_pixels", [1, 40 * 3, 40 * 7 + 5])
def test_exr_bands_interleaved_in_pieces_give_every_pixel_in_its_place(tmp_path, monkeypatch, interleave_pixels):
    """Each band of rows is interleaved into RGB a few rows at a time (rows that stay in cache); pieces
    that do not divide the band, nor the bands the image, must still put every value where it was."""
    from addon.core import probe_file

    rgb = np.random.default_rng(31).random((300, 40, 3), dtype=np.float32)  # two bands of rows
    path = tmp_path / "a.exr"
    write_exr(path, {"RGB": rgb})
    monkeypatch.setattr(probe_file, "INTERLEAVE_PIXELS", interleave_pixels)
    np.testing.assert_array_equal(read_probe_pixels(path), rgb)
