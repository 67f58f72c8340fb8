"""Minimal 8-bit RGB/RGBA PNG writer on the standard library (zlib), so the core needs no imaging package."""

import struct
import zlib

import numpy as np

from .output_file import write_bytes_atomically


def png_bytes(pixels):
    """PNG file contents for an H x W x 3 (RGB) or x 4 (RGBA) uint8 array, row 0 at the top."""
    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    height, width, channels = pixels.shape
    color_type = {3: 2, 4: 6}[channels]
    rows = np.zeros((height, 1 + width * channels), np.uint8)  # filter byte 0 (None) per row
    rows[:, 1:] = pixels.reshape(height, -1)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    header = struct.pack(">IIBBBBB", width, height, 8, color_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
            + chunk(b"IEND", b""))


def write_png(path, pixels):
    write_bytes_atomically(path, png_bytes(pixels))
