"""Reading a Radiance .hdr into a float32 image: the core's decoder (addon/core/radiance.py) on
1 to thread_count() threads against OpenImageIO's reader, read whole and in bands of 64 scanlines,
with its thread pool at 1 thread and at all cores, and against OpenCV (opencv-python-headless)
and imagecodecs where they are installed.

    .venv/bin/python benchmarks/bench_hdr_read.py [--sizes 8192] [--repeats 7]

The probes are bench_end_to_end.py's (Grace upsampled, out/benchmark-probes/) at each width,
and the 1K ones of ../shared/hdri/polyhaven_1k as they are. Each read is a process of its own,
as the command line's is (a process's first touch of its memory costs more than later ones);
the readers take turns, --repeats times, so that a busy machine slows all alike. Shown: the
best and the median seconds of the read itself (imports left out), the best CPU seconds of the
process's threads together, and the best time's ratio to OpenImageIO in bands, the reader the
command line used before. Each reader's image is compared bit for bit with OpenImageIO's, on these
files and on one of every mantissa and exponent (OpenImageIO's table of 2^(e - 136) is one float32
step low at three exponents; Blender reads .hdr through OpenImageIO).
"""

import argparse
import glob
import json
import os
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench_end_to_end import PROBES, SOURCE, benchmark_probe  # noqa: E402
from machine import load_average, machine_report  # noqa: E402

from addon.core.parallel import limit_threads, thread_count  # noqa: E402
from addon.core.radiance import read_radiance  # noqa: E402

BASELINE = "OpenImageIO, bands, all cores"


def openimageio_reader(bands, threads):
    """OpenImageIO's ImageInput with its thread pool at ``threads`` (0: all cores), the image read
    whole or in bands of 64 scanlines into a preallocated float32 image."""

    def read(path):
        import OpenImageIO

        OpenImageIO.attribute("threads", threads)
        image = OpenImageIO.ImageInput.open(path)
        spec = image.spec()
        if not bands:
            pixels = image.read_image(0, 0, 0, 3, "float")
        else:
            pixels = np.empty((spec.height, spec.width, 3), np.float32)
            for start in range(0, spec.height, 64):
                stop = min(start + 64, spec.height)
                pixels[start:stop] = image.read_scanlines(0, 0, start, stop, 0, 0, 3, "float")
        image.close()
        return pixels

    return read


def ours(threads):
    def read(path):
        limit_threads(threads)
        return read_radiance(path)

    return read


def opencv(path):
    import cv2

    return cv2.imread(path, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)[:, :, ::-1]


def imagecodecs_reader(path):
    import imagecodecs

    with open(path, "rb") as handle:
        return imagecodecs.rgbe_decode(handle.read())


def readers():
    """Reader names and their functions, those whose package is missing left out."""
    found = {BASELINE: openimageio_reader(True, 0), "OpenImageIO, bands, 1 thread": openimageio_reader(True, 1),
             "OpenImageIO, whole, all cores": openimageio_reader(False, 0),
             "OpenImageIO, whole, 1 thread": openimageio_reader(False, 1)}
    found.update({f"ours, {threads} thread{'s' if threads > 1 else ''}": ours(threads)
                  for threads in range(1, thread_count() + 1)})
    found.update({"OpenCV": opencv, "imagecodecs": imagecodecs_reader})
    for name, module in (("OpenImageIO", "OpenImageIO"), ("OpenCV", "cv2"), ("imagecodecs", "imagecodecs")):
        try:
            __import__(module)
        except ImportError:
            found = {key: reader for key, reader in found.items() if not key.startswith(name)}
    return found


def worker(name, path, compare_to):
    """One read in this process: its seconds and CPU seconds, and whether the image is bit for bit
    the one saved at ``compare_to`` (where given)."""
    reader = readers()[name]
    for module in ("OpenImageIO", "cv2", "imagecodecs"):  # imported before the clock starts
        try:
            __import__(module)
        except ImportError:
            pass
    cpu, started = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    pixels = reader(path)
    seconds, after = time.perf_counter() - started, resource.getrusage(resource.RUSAGE_SELF)
    same = bool(np.array_equal(pixels, np.load(compare_to))) if compare_to else None
    print(json.dumps({"seconds": seconds, "cpu": after.ru_utime + after.ru_stime - cpu.ru_utime - cpu.ru_stime,
                      "same": same}))


def every_mantissa_and_exponent():
    """A flat 256 x 256 .hdr whose row e holds the pixels (m, m, m, e), m = 0..255."""
    path = os.path.join(PROBES, "every_mantissa_and_exponent.hdr")
    exponents, mantissas = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    pixels = np.stack([mantissas, mantissas, mantissas, exponents], axis=-1).astype(np.uint8)
    os.makedirs(PROBES, exist_ok=True)
    with open(path, "wb") as handle:
        handle.write(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 256 +X 256\n" + pixels.tobytes())
    return path


def measure(name, path, compare_to=""):
    output = subprocess.run([sys.executable, os.path.abspath(__file__), "--worker", name, path, compare_to],
                            check=True, capture_output=True, text=True).stdout
    return json.loads(output.splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="*", default=[8192], help="widths of the upsampled Grace")
    parser.add_argument("--repeats", type=int, default=7, help="reads of each file by each reader, taking turns")
    parser.add_argument("--no-1k", action="store_true", help="leave out ../shared/hdri/polyhaven_1k")
    parser.add_argument("--worker", nargs=3, metavar=("READER", "PATH", "COMPARE_TO"), help=argparse.SUPPRESS)
    arguments = parser.parse_args()
    if arguments.worker:
        return worker(*arguments.worker)
    groups = [(f"{size // 1024}K", [benchmark_probe(size, "hdr")]) for size in arguments.sizes]
    small = sorted(glob.glob(os.path.join(os.path.dirname(os.path.dirname(SOURCE)), "polyhaven_1k", "*.hdr")))
    if small and not arguments.no_1k:
        groups.append((f"{len(small)} 1K files, together", small))
    names = list(readers())
    loads = [load_average()]
    same = {name: True for name in names}
    for path in [every_mantissa_and_exponent()] + [path for _, paths in groups for path in paths]:
        reference = path + ".openimageio.npy"
        np.save(reference, openimageio_reader(True, 0)(path))
        for name in names:
            same[name] &= measure(name, path, reference)["same"]
        os.remove(reference)
    runs = {(name, path): [] for name in names for _, paths in groups for path in paths}
    for _ in range(arguments.repeats):
        for _, paths in groups:
            for path in paths:
                for name in names:
                    runs[name, path].append(measure(name, path))
        loads.append(load_average())
    print(machine_report(loads))
    print(f"\n{arguments.repeats} reads of each file by each reader, taking turns, each in a process of its own. "
          f"Seconds of the read: best (its ratio to {BASELINE}) / median; CPU seconds of all its threads, best.\n")
    print("| reader | " + " | ".join(label for label, _ in groups) + " | same float32 values as OpenImageIO |")
    print("|---|" + "---|" * len(groups) + "---|")

    def total(name, paths, key, pick):
        return sum(pick([run[key] for run in runs[name, path]]) for path in paths)

    for name in names:
        cells = []
        for _, paths in groups:
            best, baseline = total(name, paths, "seconds", min), total(BASELINE, paths, "seconds", min)
            cells.append(f"{best:.2f} ({best / baseline:.2f}) / {total(name, paths, 'seconds', statistics.median):.2f}"
                         f"; CPU {total(name, paths, 'cpu', min):.2f}")
        print(f"| {name} | " + " | ".join(cells) + f" | {'yes' if same[name] else 'no'} |")


if __name__ == "__main__":
    main()
