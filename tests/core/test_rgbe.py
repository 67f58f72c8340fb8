"""The Radiance .hdr reader on files written here by the format's own rules (Greg Ward's
'new' run-length scanlines, and flat ones), so that it is checked without Blender or ../shared.

Pixels are checked against mantissa * 2^(exponent - 136) to within one float32 step, and, where
OpenImageIO is installed, against its reader bit for bit: Blender reads .hdr through OpenImageIO,
whose table of 2^(e - 136) is one float32 step low at a few exponents (40, 223 and 226 of all 256),
and the reader matches Blender's loader bit for bit (tests/core/test_probe_files.py)."""

import time
import tracemalloc

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from addon.core.probe import ProbeError
from addon.core.probe_file import read_probe_pixels


def run_length_channel(values):
    """One channel of one scanline: runs of 3 or more equal bytes as (128 + n, byte), n <= 127;
    everything else as literals (n, n bytes), n <= 128."""
    out, position, literal = bytearray(), 0, bytearray()

    def flush():
        while literal:
            out.extend([min(len(literal), 128)] + list(literal[:128]))
            del literal[:128]

    while position < len(values):
        run = 1
        while position + run < len(values) and values[position + run] == values[position] and run < 127:
            run += 1
        if run >= 3:
            flush()
            out.extend([128 + run, values[position]])
            position += run
        else:
            literal.append(values[position])
            position += 1
    flush()
    return bytes(out)


def write_radiance(path, rgbe, orientation=b"-Y", columns=b"+X", run_length=True, header=b"FORMAT=32-bit_rle_rgbe\n",
                   trailer=b""):
    """An .hdr file of the H x W x 4 bytes ``rgbe``, stored as its resolution line says: -Y rows top
    first, +Y bottom first; +X columns left first, -X right first. ``run_length``: whether the
    scanlines are run-length encoded, or one such flag per scanline in the order they are stored."""
    height, width = rgbe.shape[:2]
    stored = rgbe[::-1] if orientation == b"+Y" else rgbe
    stored = stored[:, ::-1] if columns == b"-X" else stored
    kinds = [run_length] * height if isinstance(run_length, bool) else run_length
    body = bytearray()
    for row, encoded in zip(stored.astype(np.uint8), kinds):
        if encoded:
            body.extend([2, 2, width >> 8, width & 255])
            for channel in range(4):
                body.extend(run_length_channel(bytes(row[:, channel])))
        else:
            body.extend(row.tobytes())
    path.write_bytes(b"#?RADIANCE\n" + header + b"\n" + orientation + b" %d " % height + columns + b" %d\n" % width
                     + bytes(body) + trailer)
    return path


def expected_radiance(rgbe):
    """Mantissa * 2^(exponent - 136), exponent 0 black (Blender's and Radiance's rule)."""
    exponent = rgbe[..., 3].astype(np.float64)
    scale = np.where(exponent > 0, 2.0 ** (exponent - 136), 0.0)
    return (rgbe[..., :3] * scale[..., None]).astype(np.float32)


def assert_decodes_to(decoded, rgbe):
    assert decoded.dtype == np.float32 and decoded.shape == rgbe.shape[:2] + (3,)
    np.testing.assert_array_max_ulp(decoded, expected_radiance(rgbe), maxulp=1)


@st.composite
def rgbe_images(draw):
    height, width = draw(st.integers(1, 5)), draw(st.integers(8, 300))
    byte = st.integers(0, 255)
    if draw(st.booleans()):  # long runs of one value, as in skies
        pixels = np.repeat(draw(arrays(np.uint8, (height, 3, 4), elements=byte)), -(-width // 3), axis=1)[:, :width]
    else:
        pixels = draw(arrays(np.uint8, (height, width, 4), elements=byte))
    return np.ascontiguousarray(pixels)


@given(rgbe_images(), st.sampled_from([b"-Y", b"+Y"]), st.sampled_from([b"+X", b"-X"]))
def test_run_length_files_decode_to_their_pixels(tmp_path_factory, rgbe, orientation, columns):
    path = write_radiance(tmp_path_factory.mktemp("hdr") / "probe.hdr", rgbe, orientation, columns)
    assert_decodes_to(read_probe_pixels(path), rgbe)


def as_shown(pixels, orientation):
    """OpenImageIO's pixels, in the order the file stores them, turned as its Orientation attribute
    says the picture is shown: 2 flipped left-right, 3 turned half a turn, 4 flipped top-bottom."""
    return {1: pixels, 2: pixels[:, ::-1], 3: pixels[::-1, ::-1], 4: pixels[::-1]}[orientation]


def openimageio_pixels(path):
    OpenImageIO = pytest.importorskip("OpenImageIO")
    image = OpenImageIO.ImageInput.open(str(path))
    try:
        return as_shown(image.read_image(0, 0, 0, 3, "float"), image.spec().get_int_attribute("Orientation", 1))
    finally:
        image.close()


@st.composite
def mixed_files(draw):
    """An image, how it is stored, and which of its scanlines are run-length encoded (the others flat;
    a flat scanline never starts 2 2, which would make it read as run-length)."""
    rgbe = draw(rgbe_images())
    kinds = draw(st.lists(st.booleans(), min_size=len(rgbe), max_size=len(rgbe)))
    orientation, columns = draw(st.sampled_from([b"-Y", b"+Y"])), draw(st.sampled_from([b"+X", b"-X"]))
    stored_first = 0 if columns == b"+X" else -1
    for stored_row, encoded in enumerate(kinds):
        row = stored_row if orientation == b"-Y" else len(rgbe) - 1 - stored_row
        if not encoded and tuple(rgbe[row, stored_first, :2]) == (2, 2):
            rgbe[row, stored_first, 0] = 7
    return rgbe, kinds, orientation, columns


@given(mixed_files())
def test_flat_and_run_length_scanlines_mix_in_one_file(tmp_path_factory, case):
    """Each scanline is flat or run-length encoded by its own first bytes, as OpenImageIO reads it."""
    rgbe, kinds, orientation, columns = case
    path = write_radiance(tmp_path_factory.mktemp("hdr") / "mixed.hdr", rgbe, orientation, columns, run_length=kinds)
    assert_decodes_to(read_probe_pixels(path), rgbe)


@given(mixed_files())
def test_files_decode_to_openimageios_float32_values(tmp_path_factory, case):
    rgbe, kinds, orientation, columns = case
    path = write_radiance(tmp_path_factory.mktemp("hdr") / "mixed.hdr", rgbe, orientation, columns, run_length=kinds)
    np.testing.assert_array_equal(read_probe_pixels(path), openimageio_pixels(path))


def test_every_mantissa_and_exponent_decodes_as_openimageio(tmp_path):
    """All 65536 pairs (m, e), flat and run-length encoded: OpenImageIO's float32 bits, which are
    m * 2^(e - 136) but one float32 step below it at exponents 40, 223 and 226."""
    exponents, mantissas = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    rgbe = np.stack([mantissas, mantissas[:, ::-1], mantissas, exponents], axis=-1).astype(np.uint8)
    for run_length in (False, True):
        path = write_radiance(tmp_path / f"all_{run_length}.hdr", rgbe, run_length=run_length)
        decoded = read_probe_pixels(path)
        np.testing.assert_array_equal(decoded, openimageio_pixels(path))
        exact = expected_radiance(rgbe)
        assert sorted(set(np.nonzero(decoded != exact)[0])) == [40, 223, 226]


def test_marks_that_only_look_like_scanline_starts_are_pixels(tmp_path):
    """2 2 0 130 starts every run-length scanline 130 pixels wide. Here it is also a flat scanline's
    first pixel but one, literal pixels in the middle of a run-length scanline, and, in the last
    scanline, that scanline's own first packet and its first bytes: a literal of 2 (the bytes 2, 0),
    then a run of 2 sevens and a run of 126 nines."""
    width, mark = 130, [2, 2, 0, 130]
    rgbe = np.random.default_rng(7).integers(3, 256, (4, width, 4), dtype=np.uint8)
    rgbe[0, 1] = mark  # flat scanline
    rgbe[1, 50:54, 0] = mark  # literal bytes of a run-length scanline's red channel
    rgbe[2, 60:64, 3] = mark
    red = bytes([2, 2, 0, 130, 7, 254, 9])
    others = b"".join(bytes([128 + 65, value, 128 + 65, value]) for value in (5, 6, 140))
    last = np.stack([np.array([2, 0, 7, 7] + [9] * 126)] + [np.full(width, value) for value in (5, 6, 140)], axis=1)
    path = write_radiance(tmp_path / "marks.hdr", rgbe[:3], run_length=[False, True, True])
    data = path.read_bytes().replace(b"-Y 3 ", b"-Y 4 ")
    path.write_bytes(data + bytes(mark) + red + others)
    expected = np.concatenate([rgbe[:3], last[None].astype(np.uint8)])
    assert_decodes_to(read_probe_pixels(path), expected)
    np.testing.assert_array_equal(read_probe_pixels(path), openimageio_pixels(path))


@pytest.mark.parametrize("rows_per_band", [1, 2])
def test_bytes_between_scanlines_are_read_as_openimageio_reads_them(tmp_path, monkeypatch, rows_per_band):
    """Two rows: a run-length scanline, 12 W bytes that start no scanline, then a second run-length
    scanline. OpenImageIO reads the first 4 W of those bytes as the second row, flat, and ignores the
    rest. The marks (two, as many as the rows) seem to be the scanlines, but the first one runs on
    over the junk to the second; with one row per band, its uses would also lie where the second
    row's floats go."""
    from addon.core import radiance

    width = 40
    monkeypatch.setattr(radiance, "PIXELS_PER_BAND", width * rows_per_band)
    rgbe = np.random.default_rng(13).integers(3, 256, (3, width, 4), dtype=np.uint8)
    junk = np.random.default_rng(14).integers(3, 256, 12 * width, dtype=np.uint8)
    first = write_radiance(tmp_path / "first.hdr", rgbe[:1]).read_bytes().replace(b"-Y 1 ", b"-Y 2 ")
    second = write_radiance(tmp_path / "second.hdr", rgbe[2:]).read_bytes()
    path = tmp_path / "junk.hdr"
    path.write_bytes(first + junk.tobytes() + second[second.index(bytes([2, 2, 0, width])):])
    expected = np.concatenate([rgbe[:1], junk[:4 * width].reshape(1, width, 4)])
    assert_decodes_to(read_probe_pixels(path), expected)
    np.testing.assert_array_equal(read_probe_pixels(path), openimageio_pixels(path))


def test_old_style_repeat_pixels_and_bytes_after_the_last_scanline_are_pixels_and_ignored(tmp_path):
    """A flat pixel 1 1 1 n repeated the pixel before it in Radiance's first run-length rule; OpenImageIO,
    and so Blender, read it as the pixel it is. Bytes after the last scanline (here a scanline's mark
    and more) are not pixels."""
    rgbe = np.random.default_rng(8).integers(3, 256, (2, 12, 4), dtype=np.uint8)
    rgbe[0, 5] = (1, 1, 1, 3)
    rgbe[1, 0] = (1, 1, 1, 200)
    path = write_radiance(tmp_path / "old.hdr", rgbe, run_length=[False, True], trailer=bytes([2, 2, 0, 12, 1, 2, 3]))
    assert_decodes_to(read_probe_pixels(path), rgbe)


@pytest.mark.parametrize("threads", [1, 3])
def test_many_scanlines_decode_alike_on_any_number_of_threads(tmp_path, thread_limit, threads):
    """2100 scanlines of 64 pixels: more than one group of scanlines walked per thread (at least
    1024 each) and bands of 1024 rows expanded per step, on 1 and on 3 threads."""
    thread_limit(threads)
    rng = np.random.default_rng(9)
    rgbe = np.repeat(rng.integers(0, 256, (2100, 16, 4), dtype=np.uint8), 4, axis=1)
    rgbe[::3] = rng.integers(0, 256, (700, 64, 4), dtype=np.uint8)
    assert_decodes_to(read_probe_pixels(write_radiance(tmp_path / "tall.hdr", rgbe)), rgbe)


def test_a_file_cut_inside_a_scanline_names_it(tmp_path):
    """Cut in the middle of scanline 3 (the marks of 4 and 5 gone) or one byte short of the end."""
    rgbe = np.random.default_rng(10).integers(3, 256, (6, 40, 4), dtype=np.uint8)  # no byte 2: no marks but the six
    data = write_radiance(tmp_path / "whole.hdr", rgbe).read_bytes()
    mark = bytes([2, 2, 0, 40])
    starts = [index for index in range(len(data)) if data.startswith(mark, index)]
    assert len(starts) == 6
    for cut, row in (((starts[3] + starts[4]) // 2, 3), (len(data) - 1, 5)):
        (tmp_path / "cut.hdr").write_bytes(data[:cut])
        with pytest.raises(ProbeError) as error:
            read_probe_pixels(tmp_path / "cut.hdr")
        assert str(error.value) == (f"{tmp_path / 'cut.hdr'}: the Radiance file is truncated or corrupt "
                                    f"(it ends in scanline {row})")


def test_flat_files_and_the_rgbe_signature(tmp_path):
    rgbe = np.random.default_rng(4).integers(0, 256, (3, 5, 4), dtype=np.uint8)
    path = write_radiance(tmp_path / "flat.hdr", rgbe, run_length=False)
    assert_decodes_to(read_probe_pixels(path), rgbe)
    path.write_bytes(b"#?RGBE" + path.read_bytes()[len(b"#?RADIANCE"):])  # the older signature
    assert_decodes_to(read_probe_pixels(path), rgbe)
    wide = np.random.default_rng(5).integers(0, 256, (2, 40, 4), dtype=np.uint8)  # flat although wide enough for RLE
    wide[:, 0, :2] = (7, 9)
    path = write_radiance(tmp_path / "wide_flat.hdr", wide, run_length=False)
    assert_decodes_to(read_probe_pixels(path), wide)


def test_header_lines_other_than_the_format_are_ignored(tmp_path):
    rgbe = np.full((2, 10, 4), 128, np.uint8)
    path = write_radiance(tmp_path / "a.hdr", rgbe, header=b"# made by a test\nEXPOSURE=1.0\nFORMAT=32-bit_rle_rgbe\n")
    assert_decodes_to(read_probe_pixels(path), rgbe)


def corrupt(data, scanline_start, width):
    """Variants of a valid file, each broken in one way, with the message the reader must give.
    The pixel bytes are never 0, so no count is 0 and [2, 2, 0, W] marks only scanline starts."""
    second = data.index(bytes([2, 2, 0, width]), scanline_start + 4)
    broken = "the Radiance file is truncated or corrupt "
    return {
        "wrong width": (data[:scanline_start + 2] + bytes([width >> 8, (width & 255) ^ 1]) + data[scanline_start + 4:],
                        broken + f"(scanline 0 says it is {width ^ 1} pixels wide, not {width})"),
        "zero count": (data[:scanline_start + 4] + b"\x00" + data[scanline_start + 5:],
                       broken + "(bad run-length data in scanline 0)"),
        "cut short": (data[:-3], broken + "(it ends in scanline 1)"),
        "second scanline": (data[:second + 3] + bytes([width + 1]) + data[second + 4:],
                            broken + f"(scanline 1 says it is {width + 1} pixels wide, not {width})"),
    }


@pytest.mark.parametrize("case", ["wrong width", "zero count", "cut short", "second scanline"])
def test_broken_run_length_data_is_explained(tmp_path, case):
    rgbe = np.random.default_rng(6).integers(1, 256, (2, 12, 4), dtype=np.uint8)
    path = write_radiance(tmp_path / "good.hdr", rgbe)
    data = path.read_bytes()
    scanline_start = data.index(b"+X 12\n") + len(b"+X 12\n")
    broken, message = corrupt(data, scanline_start, 12)[case]
    path.write_bytes(broken)
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == f"{path}: {message}"


@pytest.mark.parametrize("content, message", [
    (b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 2 +X 4\n",
     "unsupported Radiance format FORMAT=32-bit_rle_xyze (only 32-bit_rle_rgbe)"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n-Y 2 +X 4\n",
     "not a readable Radiance .hdr file (no blank line ends its header)"),
    (b"#?RADIANCE\n\n+X 4 -Y 2\n" + bytes(32), "not a readable Radiance .hdr file (no FORMAT specifier found)"),
])
def test_broken_headers_are_explained(tmp_path, content, message):
    path = tmp_path / "broken.hdr"
    path.write_bytes(content)
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == f"{path}: {message}"


def test_a_file_that_only_starts_like_radiance_is_refused(tmp_path):
    path = tmp_path / "fake.hdr"
    path.write_bytes(b"#?SOMETHING\n\n-Y 1 +X 1\n\x80\x80\x80\x80")
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value).startswith(f"{path}: not a")


def test_literals_of_128_and_runs_of_one_and_two(tmp_path):
    """Counts 1..128 are literals (128 is the longest), 129 and up runs of count - 128 (a run of one or
    two is legal, if wasteful). Channel by channel for one scanline 130 pixels wide."""
    rng = np.random.default_rng(12)
    values = [rng.integers(1, 256, 130, dtype=np.uint8) for _ in range(4)]
    values[1][:2] = 77
    encoded = [bytes([128]) + bytes(values[0][:128]) + bytes([2]) + bytes(values[0][128:]),
               bytes([130, 77]) + bytes([128]) + bytes(values[1][2:]),
               bytes([129, values[2][0]]) + bytes([128]) + bytes(values[2][1:129]) + bytes([129, values[2][129]]),
               bytes([100]) + bytes(values[3][:100]) + bytes([30]) + bytes(values[3][100:])]
    path = tmp_path / "counts.hdr"
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 130\n" + bytes([2, 2, 0, 130]) + b"".join(encoded))
    rgbe = np.stack(values, axis=1)[None]
    assert_decodes_to(read_probe_pixels(path), rgbe)


def test_32768_pixels_wide_is_too_wide_for_run_length(tmp_path):
    """Run-length scanlines hold 8 to 32767 pixels; wider files are flat even if they start with 2, 2."""
    rgbe = np.full((1, 32768, 4), 130, np.uint8)
    rgbe[0, 0] = (2, 2, 128, 130)
    path = write_radiance(tmp_path / "wide.hdr", rgbe, run_length=False)
    assert_decodes_to(read_probe_pixels(path), rgbe)


def test_pixel_bytes_that_look_like_header_ends_are_pixels(tmp_path):
    """Only the first blank line ends the header; newlines in the pixels are data."""
    rgbe = np.full((2, 4, 4), 10, np.uint8)  # 10 is b"\n"
    path = write_radiance(tmp_path / "newlines.hdr", rgbe, run_length=False,
                          header=b"SOFTWARE=tool FORMAT=other\nFORMAT=32-bit_rle_rgbe\n")
    assert_decodes_to(read_probe_pixels(path), rgbe)


def test_a_format_line_that_is_not_text_is_named_readably(tmp_path):
    path = tmp_path / "odd.hdr"
    path.write_bytes(b"#?RADIANCE\nFORMAT=\xff\n\n-Y 1 +X 1\n\x80\x80\x80\x80")
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == f"{path}: unsupported Radiance format FORMAT=\ufffd (only 32-bit_rle_rgbe)"


def test_decoding_needs_the_image_and_the_file_and_little_more(tmp_path):
    """Peak memory while reading a 4096 x 2048 file of literals only (noise, which compresses least:
    34 MB for a 101 MB float32 image): NumPy's peak (tracemalloc) plus the file's bytes, which the
    reader holds whole, stays under 1.6 times the image. How often each byte is used waits in the
    image itself until its rows are decoded."""
    height, width = 2048, 4096
    literals = np.random.default_rng(11).integers(3, 256, (height, 4, width // 128, 128), dtype=np.uint8)
    packets = np.concatenate([np.full(literals.shape[:3] + (1,), 128, np.uint8), literals], axis=3)
    scanlines = np.concatenate([np.tile(np.array([2, 2, width >> 8, width & 255], np.uint8), (height, 1)),
                                packets.reshape(height, -1)], axis=1)
    path = tmp_path / "noise.hdr"
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (height, width) + scanlines.tobytes())
    del literals, packets, scanlines
    tracemalloc.start()
    try:
        pixels = read_probe_pixels(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert (peak + path.stat().st_size) / pixels.nbytes < 1.6


def test_a_band_held_up_does_not_lose_its_uses_to_the_rows_after_it(tmp_path, monkeypatch, thread_limit):
    """The uses of each byte wait in the image until read. The band of the last rows, read first,
    is held up 0.3 s while two other threads decode the 63 bands below it, whose rows cover the
    place where its uses wait: it still reads its own, so the file's packets are walked once, not
    again to recover (bands of 4 scanlines of 64 noisy pixels)."""
    from addon.core import radiance

    thread_limit(3)
    monkeypatch.setattr(radiance, "PIXELS_PER_BAND", 256)
    rgbe = np.random.default_rng(12).integers(3, 256, (256, 64, 4), dtype=np.uint8)
    path = write_radiance(tmp_path / "noise.hdr", rgbe)
    repeat, held = np.repeat, []

    def held_up(values, uses):
        if not held:
            held.append(True)
            time.sleep(0.3)
        return repeat(values, uses)

    walks, scanlines = [], radiance.RunLengthScanlines

    def counted(*arguments):
        walks.append(scanlines(*arguments))
        return walks[-1]

    monkeypatch.setattr(np, "repeat", held_up)
    monkeypatch.setattr(radiance, "RunLengthScanlines", counted)
    assert_decodes_to(read_probe_pixels(path), rgbe)
    assert held and len(walks) == 1


@given(mixed_files(), st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), min_size=1, max_size=4),
       st.integers(0, 10**6))
def test_damaged_files_decode_or_are_refused_in_one_line(tmp_path_factory, case, changes, cut):
    """Bytes changed after the header, and the file maybe cut short: the reader gives an image of the
    declared size or one ProbeError, never another exception or a hang, and where OpenImageIO
    decodes the file the same way its pixels are OpenImageIO's."""
    rgbe, kinds, orientation, columns = case
    path = write_radiance(tmp_path_factory.mktemp("hdr") / "damaged.hdr", rgbe, orientation, columns,
                          run_length=kinds)
    data = bytearray(path.read_bytes())
    start = data.index(b"X %d\n" % rgbe.shape[1]) + len(b"X %d\n" % rgbe.shape[1])
    for offset, value in changes:
        data[start + offset % (len(data) - start)] = value
    path.write_bytes(bytes(data[:max(start, len(data) - cut % (len(data) - start + 1))]))
    try:
        pixels = read_probe_pixels(path)
    except ProbeError as error:
        assert "\n" not in str(error) and str(error).startswith(f"{path}: ")
        return
    assert pixels.shape == rgbe.shape[:2] + (3,) and pixels.dtype == np.float32
    try:
        OpenImageIO = __import__("OpenImageIO")
    except ImportError:
        return
    image = OpenImageIO.ImageInput.open(str(path))
    theirs = image.read_image(0, 0, 0, 3, "float") if image else None
    if theirs is not None:
        np.testing.assert_array_equal(pixels, as_shown(theirs, image.spec().get_int_attribute("Orientation", 1)))
    if image:
        image.close()


@pytest.mark.parametrize("failure", [MemoryError(), OSError(12, "Cannot allocate memory")])
def test_no_memory_for_the_files_bytes_is_one_line(tmp_path, monkeypatch, failure):
    """The image fits in memory but the file's bytes, read after it, do not: the message names the file
    and what the two need, 24 x 2 x 3 x 4 bytes and the file's."""
    from addon.core import radiance

    path = write_radiance(tmp_path / "a.hdr", np.full((2, 24, 4), 130, np.uint8))

    def no_memory(*arguments, **options):
        raise failure

    monkeypatch.setattr(radiance.mmap, "mmap", no_memory)
    with pytest.raises(ProbeError) as error:
        read_probe_pixels(path)
    assert str(error.value) == (f"{path}: a 24x2 image needs {(576 + path.stat().st_size) / 2**30:.2f} GiB of memory, "
                                "more than is free; use a smaller image or free memory")
