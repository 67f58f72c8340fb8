"""The Radiance .hdr reader on files written here by the format's own rules (Greg Ward's
'new' run-length scanlines), so that it is checked without Blender or ../shared.

Pixels are checked against mantissa * 2^(exponent - 136) to within one float32 step: Blender's
own loader, which the reader matches bit for bit (tests/core/test_probe_files.py), rounds that
product in single precision and lands one step off at a few exponents (40, 223 and 226 of all 256)."""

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


def write_radiance(path, rgbe, orientation=b"-Y", columns=b"+X", run_length=True, header=b"FORMAT=32-bit_rle_rgbe\n"):
    """An .hdr file of the H x W x 4 bytes ``rgbe``, stored as its resolution line says: -Y rows top
    first, +Y bottom first; +X columns left first, -X right first."""
    height, width = rgbe.shape[:2]
    stored = rgbe[::-1] if orientation == b"+Y" else rgbe
    stored = stored[:, ::-1] if columns == b"-X" else stored
    body = bytearray()
    for row in stored.astype(np.uint8):
        if run_length:
            body.extend([2, 2, width >> 8, width & 255])
            for channel in range(4):
                body.extend(run_length_channel(bytes(row[:, channel])))
        else:
            body.extend(row.tobytes())
    path.write_bytes(b"#?RADIANCE\n" + header + b"\n" + orientation + b" %d " % height + columns + b" %d\n" % width
                     + bytes(body))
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
