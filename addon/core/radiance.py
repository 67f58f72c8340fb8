"""Radiance .hdr (RGBE) files decoded with NumPy on all cores, to the float32 values OpenImageIO
gives, and so Blender, which reads .hdr through it.

A file is a text header, a resolution line and H scanlines of W pixels. A scanline is flat
(W pixels of 4 bytes: R, G, B and a shared exponent E) or run-length encoded: the bytes
2 2 W>>8 W&255, then each of its four channels as packets, a run (128 + n, byte) or literals
(n, n bytes). A scanline's packets can only be read one after the other, so the decoder reads
them for all scanlines at once, each pass a few NumPy operations over thousands of them:

1. every ``2 2 W>>8 W&255`` among the pixels is taken to start a scanline (a mark);
2. the packets are walked from every mark at once, one packet of each per step, each up to
   the next mark, marking how often each byte is used: a packet's first byte never, a run's
   byte n times, literals once (as many steps as the longest scanline has packets);
3. where each walk reached the next mark with 4 W pixels, the marks are the scanlines; where
   not, the file is followed scanline by scanline as OpenImageIO reads it, each scanline the
   walks cannot vouch for walked alone, with OpenImageIO's checks and a one-line error;
4. bands of rows are expanded on all cores: each byte repeated as often as it is used gives
   the channel planes, and m * 2^(e - 136) the floats.

What OpenImageIO reads as flat is read as flat: widths under 8 or over 32767, and each
scanline that does not start 2 2. Old-style repeat pixels (1 1 1 n) are plain pixels there,
as OpenImageIO and Blender decode them. Unlike OpenImageIO, a run-length scanline whose packet
runs across two of its channels, yet whose four channels hold 4 W pixels in all (two damaged
counts that make up for each other), is decoded rather than refused: the walks count pixels
per scanline, not per channel, which would double their work.
"""

import bisect
import errno
import functools
import mmap
import re
import threading

import numpy as np

from .parallel import bands, in_threads, thread_count
from .probe import ProbeError, allocate, out_of_memory

HEADER_BYTES = 1 << 16  # the header and the resolution line must end within these
RUN_LENGTH_WIDTHS = range(8, 0x8000)  # scanline widths that may be run-length encoded
PIXELS_PER_BAND = 1 << 16  # pixels expanded per step: what np.repeat reads and writes stays in cache
LANES_PER_WALK = 1024  # fewest scanlines a thread walks: fewer cost more in calls than they save
THREADED_PIXELS = 1 << 20  # smaller images are expanded on one thread: threads would cost more than they save
STEPS_PER_BLOCK = 64  # packet steps between checks for scanlines still walking
SUPPORTED_FORMAT = b"FORMAT=32-bit_rle_rgbe"
RESOLUTION = re.compile(rb"\s*([-+])Y\s+(\d+)\s+([-+])X\s+(\d+)")
TRANSPOSED = re.compile(rb"\s*[-+]X\s+\d+\s+[-+]Y\s+\d+")

# By a packet's first byte: the bytes it takes and how often its second byte is used. A first
# byte 0 (a corrupt count, or the zero after the file) takes nothing: the walk stops there.
_FIRST_BYTES = np.arange(256)
PACKET_BYTES = np.where(_FIRST_BYTES > 128, 2, _FIRST_BYTES + 1) * (_FIRST_BYTES > 0)
RUN_USES = np.where(_FIRST_BYTES > 128, _FIRST_BYTES - 128, 1).astype(np.uint8)
# OpenImageIO's table of 2^(e - 136), written with 8 significant digits, which puts three of its
# entries (e = 40, 223, 226) one float32 step below the power of two; exponent 0 is black.
EXPONENT_SCALES = np.array([0.0] + [float(f"{2.0 ** (e - 136):.8g}") for e in range(1, 256)], np.float32)


def read_radiance(path):
    """Float32 RGB pixels of a Radiance .hdr, row 0 at the top of the picture."""
    with open(path, "rb") as handle:
        head = handle.read(HEADER_BYTES)
        size = handle.seek(0, 2)
    width, height, flip_rows, flip_columns, pixels_at = read_header(path, head)
    what = f"{path}: a {width}x{height} image"
    pixels = allocate((height, width, 3), np.float32, what)
    target = pixels[::-1] if flip_rows else pixels
    target = target[:, ::-1] if flip_columns else target
    try:
        memory, size = file_bytes(path, size)
        # The bytes' uses can wait in the first bytes of the image (byte i of the image for byte i
        # of the file) while its rows are decoded from the last to the first (decode_bands): row r's
        # floats start at 12 W r, past the uses of all rows before it (a scanline takes at most 5 W bytes).
        room = pixels.reshape(-1).view(np.uint8)[:size + 2] if not flip_rows and size + 2 <= pixels.nbytes else None
        decode(memory, size, pixels_at, target, room, path)
    except MemoryError:
        raise out_of_memory(what, pixels.nbytes + size) from None
    except OSError as error:
        if error.errno != errno.ENOMEM:
            raise
        raise out_of_memory(what, pixels.nbytes + size) from None
    return pixels


def read_header(path, head):
    """(width, height, flip rows, flip columns, where the pixels start) from the file's first bytes."""
    unreadable = f"{path}: not a readable Radiance .hdr file"
    header_end = head.find(b"\n\n")
    if header_end < 0:
        raise ProbeError(f"{unreadable} (no blank line ends its header)")
    formats = [line.strip() for line in head[:header_end].split(b"\n") if line.startswith(b"FORMAT=")]
    for line in formats:
        if line != SUPPORTED_FORMAT:
            raise ProbeError(f"{path}: unsupported Radiance format {line.decode(errors='replace')} "
                             "(only 32-bit_rle_rgbe)")
    if not formats:
        raise ProbeError(f"{unreadable} (no FORMAT specifier found)")
    line_end = head.find(b"\n", header_end + 2)
    line = head[header_end + 2:line_end] if line_end >= 0 else b""
    if TRANSPOSED.match(line):
        raise ProbeError(f"{path}: unsupported Radiance resolution line (only ±Y H ±X W)")
    match = RESOLUTION.match(line)
    if match is None:
        raise ProbeError(f"{unreadable} (no resolution line such as -Y 512 +X 1024 after its header)")
    rows_sign, height, columns_sign, width = match.groups()
    if int(width) == 0 or int(height) == 0:
        raise ProbeError(f"{unreadable} (its resolution line declares no pixels)")
    return int(width), int(height), rows_sign == b"+", columns_sign == b"-", line_end + 1


def corrupt(path, reason):
    return ProbeError(f"{path}: the Radiance file is truncated or corrupt ({reason})")


def file_bytes(path, size):
    """The file's bytes and one zero byte after them, and how many bytes were read. They are read
    into private memory backed by huge pages where the system has them: walking the packets of
    thousands of scanlines at once touches as many places in the file at each step."""
    private = {"flags": mmap.MAP_PRIVATE} if hasattr(mmap, "MAP_PRIVATE") else {}  # not shared memory, whose
    memory = mmap.mmap(-1, size + 1, **private)  # pages are small
    if hasattr(mmap, "MADV_HUGEPAGE"):
        memory.madvise(mmap.MADV_HUGEPAGE)
    read = 0
    with open(path, "rb", buffering=0) as handle, memoryview(memory) as view:
        while read < size:
            count = handle.readinto(view[read:size])
            if not count:
                break
            read += count
    return memory, read


def decode(memory, size, pixels_at, target, room, path):
    """Decode the scanlines in the first ``size`` bytes of ``memory`` into ``target``, row y of
    the file into target[y]; ``room``, where given, holds the bytes' uses until they are read."""
    height, width = target.shape[:2]
    marks = scanline_marks(memory, pixels_at, size, width)
    scanlines = RunLengthScanlines(memory, size, width, marks, room)
    starts, ends = scanlines.starts, scanlines.ends
    fast = len(starts) == height and starts[0] == pixels_at and np.array_equal(ends[:-1], starts[1:])
    if fast:  # nearly every file: each mark starts a scanline, in order
        scanlines.walk_alone(height - 1, height - 1, path)  # the last one: nothing after it stops it
    pieces = [("run-length", 0, 0, height)] if fast else scanline_pieces(scanlines, pixels_at, height, path)
    decoded = decode_bands(scanlines_bands(scanlines, pieces, target))
    if decoded is None:  # rows would overwrite uses still to be read (scanlines of more than 5 W bytes)
        decode(memory, size, pixels_at, target, None, path)
    elif not decoded and fast:  # a walk ended at the next mark without its pixels: follow the file instead
        scanlines = RunLengthScanlines(memory, size, width, marks, room)
        decode_bands(scanlines_bands(scanlines, scanline_pieces(scanlines, pixels_at, height, path), target))


def decode_bands(bands):
    """Decode ``bands`` (scanlines_bands) from the last rows to the first on all cores: a band reads
    its bytes and their uses, then writes its rows once every band before it whose uses lie where
    those rows go has read them. Returns whether every band's bytes made its rows; None, decoding
    nothing, if some band's rows would go where the uses of a band after it lie."""
    bands = bands[::-1]
    readers = [(reads, index) for index, (_, _, _, reads) in enumerate(bands) if reads]
    lows, highs = [-low for (low, _), _ in readers], [-high for (_, high), _ in readers]  # rising: reads fall
    waits = [[reader for _, reader in readers[bisect.bisect_right(lows, -high):bisect.bisect_left(highs, -low)]]
             for _, _, (low, high), _ in bands]
    if any(reader > index for index, readers_below in enumerate(waits) for reader in readers_below):
        return None
    have_read = [threading.Event() for _ in bands]

    def decode_band(index):
        read, into, _, _ = bands[index]
        try:
            channels = read()
        finally:
            have_read[index].set()
        for reader in waits[index]:
            have_read[reader].wait()
        if channels is None:
            return False
        rgbe_to_float(channels, into)
        return True

    if sum(into.shape[0] * into.shape[1] for _, into, _, _ in bands) < THREADED_PIXELS:
        return all([decode_band(index) for index in range(len(bands))])
    return all(in_threads(decode_band, range(len(bands))))


def scanline_marks(memory, pixels_at, size, width):
    """Offsets of every ``2 2 W>>8 W&255`` among the pixels, where run-length scanlines may start."""
    if width not in RUN_LENGTH_WIDTHS:
        return []
    mark = bytes((2, 2, width >> 8, width & 255))
    marks, found = [], memory.find(mark, pixels_at, size)
    while found >= 0:
        marks.append(found)
        found = memory.find(mark, found + 1, size)
    return marks


class RunLengthScanlines:
    """Run-length scanlines that may start at ``starts`` (lanes), walked all at once, in one group
    of lanes per thread, each up to the next start: where each ended, and ``uses``, how often each
    byte of the file is used by their pixels (a packet's first byte never, a run's byte n times,
    a literal once)."""

    def __init__(self, memory, size, width, starts, room=None):
        self.memory, self.size, self.width = memory, size, width
        self.data = np.frombuffer(memory, np.uint8, count=size + 1)
        self.starts = np.array(starts, np.int64)
        self.limits = np.append(self.starts[1:], size)[:len(self.starts)]
        if room is None or not len(self.starts):
            self.uses = np.ones(size + 2 if len(self.starts) else 0, np.uint8)
        else:
            self.uses = room
            room.fill(1)
        groups = bands(len(self.starts), max(1, min(thread_count(), len(self.starts) // LANES_PER_WALK)))
        self.ends = np.concatenate(in_threads(self.walk, groups)) if groups else np.zeros(0, np.int64)
        for offset in range(4):  # the 2 2 W>>8 W&255 of each, where the walks that got there stood
            self.uses[self.starts + offset] = 0

    def walk(self, lanes):
        """Walk the packets of the scanlines ``lanes``, one packet of each per step, marking the
        uses of their bytes; each stops at its limit, the next start, or at a first byte 0 (a
        corrupt count, or the zero after the file). Returns where each stopped."""
        data, uses, after_uses = self.data, self.uses, self.uses[1:]
        ends = self.starts[lanes] + 4
        walking, limits, position = np.arange(len(ends)), self.limits[lanes], ends.copy()
        code, run_uses, packet_bytes = (np.empty(len(ends), dtype) for dtype in (np.uint8, np.uint8, np.int64))
        while len(walking):
            for _ in range(STEPS_PER_BLOCK):
                data.take(position, out=code, mode="clip")
                uses.put(position, 0)
                after_uses.put(position, RUN_USES.take(code, out=run_uses))
                position += PACKET_BYTES.take(code, out=packet_bytes)
                np.minimum(position, limits, out=position)
            ends[walking] = position
            going = (position < limits) & (data.take(position, mode="clip") != 0)
            walking, limits, position = walking[going], limits[going], position[going]
            code, run_uses, packet_bytes = code[:len(walking)], run_uses[:len(walking)], packet_bytes[:len(walking)]
        return ends

    def walk_alone(self, lane, row, path):
        """Walk the scanline ``lane`` (the file's row ``row``) by itself, as OpenImageIO reads it,
        for one the walk of all could not vouch for; mark its uses and where it ends, or raise
        the error of what is wrong with it."""
        memory, size, width, start = self.memory, self.size, self.width, int(self.starts[lane])
        heads, runs, counts = [], [], []
        position = start + 4
        for _ in range(4):
            left = width
            while left:
                if position + 2 > size:
                    raise corrupt(path, f"it ends in scanline {row}")
                code = memory[position]
                count = code - 128 if code > 128 else code
                if count == 0 or count > left:
                    raise corrupt(path, f"bad run-length data in scanline {row}")
                heads.append(position)
                if code > 128:
                    runs.append(position + 1)
                    counts.append(count)
                    position += 2
                else:
                    position += 1 + count
                    if position > size:
                        raise corrupt(path, f"it ends in scanline {row}")
                left -= count
        self.uses[start:position] = 1
        self.uses[start:start + 4] = 0
        self.uses[heads] = 0
        self.uses[runs] = counts
        self.ends[lane] = position
        return position

    def vouched(self):
        """Whether each walk stopped at the next start with 4 W pixels used: a whole scanline."""
        edges = np.stack([self.starts, self.ends], axis=1).ravel()
        pixels = np.add.reduceat(self.uses, edges, dtype=np.int64)[::2] if len(edges) else np.zeros(0, np.int64)
        return (self.ends == self.limits) & (pixels == 4 * self.width)

    def channels(self, lanes):
        """The channel planes of the chained scanlines ``lanes``, each byte repeated as often as it
        is used, or None if that does not make 4 W pixels a scanline in all."""
        base, stop = self.starts[lanes.start], self.ends[lanes.stop - 1]
        planes = np.repeat(self.data[base:stop], self.uses[base:stop])
        if planes.size != (lanes.stop - lanes.start) * 4 * self.width:
            return None
        return planes.reshape(-1, 4, self.width).transpose(1, 0, 2)


def scanline_pieces(scanlines, pixels_at, height, path):
    """Follow the file scanline by scanline, as OpenImageIO reads it, for a file whose marks are
    not simply its scanlines (flat scanlines, marks among the pixels, damage): its runs of
    scanlines of one kind, (kind, first row, first lane or offset, scanlines), or the error of
    its first broken scanline."""
    memory, size, width = scanlines.memory, scanlines.size, scanlines.width
    lane_at = {start: lane for lane, start in enumerate(scanlines.starts.tolist())}
    vouched = scanlines.vouched()
    pieces = []
    position = pixels_at
    for row in range(height):
        head = memory[position:min(position + 4, size)]
        if width in RUN_LENGTH_WIDTHS and len(head) == 4 and head[:2] == b"\x02\x02" and not head[2] & 0x80:
            declared = head[2] << 8 | head[3]
            if declared != width:
                raise corrupt(path, f"scanline {row} says it is {declared} pixels wide, not {width}")
            lane = lane_at[position]
            end = int(scanlines.ends[lane]) if vouched[lane] else scanlines.walk_alone(lane, row, path)
            kind, at, step = "run-length", lane, 1
        else:
            if position + 4 * width > size:
                raise corrupt(path, f"it ends in scanline {row}")
            kind, at, step, end = "flat", position, 4 * width, position + 4 * width
        last = pieces[-1] if pieces else None
        if last and last[0] == kind and at == last[2] + last[3] * step:
            pieces[-1] = (kind, last[1], last[2], last[3] + 1)
        else:
            pieces.append((kind, row, at, 1))
        position = end
    return pieces


def scanlines_bands(scanlines, pieces, target):
    """The bands of rows of each piece, in order: (what gives the band's channels, its rows of
    ``target``, the bytes those rows take in the image, the bytes of the image its uses take if
    they wait there, else None)."""
    bands, rows_per_band, width = [], max(1, PIXELS_PER_BAND // scanlines.width), scanlines.width
    uses_in_image = scanlines.uses.base is not None
    for kind, row, at, count in pieces:
        for first in range(0, count, rows_per_band):
            rows = slice(row + first, row + min(first + rows_per_band, count))
            if kind == "run-length":
                lanes = slice(at + first, at + rows.stop - row)
                read = functools.partial(scanlines.channels, lanes)
                reads = (int(scanlines.starts[lanes.start]), int(scanlines.ends[lanes.stop - 1]))
            else:
                offset = at + 4 * width * first
                flat = scanlines.data[offset:offset + 4 * width * (rows.stop - rows.start)]
                read, reads = functools.partial(flat.reshape(-1, width, 4).transpose, 2, 0, 1), None
            bands.append((read, target[rows], (12 * width * rows.start, 12 * width * rows.stop),
                          reads if uses_in_image else None))
    return bands


def rgbe_to_float(channels, into):
    """into[..., c] = channels[c] * 2^(channels[3] - 136), as OpenImageIO's table gives it."""
    scales = np.take(EXPONENT_SCALES, channels[3])
    for channel in range(3):
        np.multiply(channels[channel], scales, out=into[..., channel])
