"""Reading a Radiance .hdr into a float32 image: the core's decoder (addon/core/radiance.py) on
1 to thread_count() threads against OpenImageIO's reader, read whole and in bands of 64 scanlines,
with its thread pool at 1 thread and at all cores, and against OpenCV (opencv-python-headless)
and imagecodecs where they are installed.

    .venv/bin/python benchmarks/bench_hdr_read.py [--sizes 8192 1024] [--repeats 5]

The probes are bench_end_to_end.py's (Grace upsampled, out/benchmark-probes/) at each width,
and the 1K ones of ../shared/hdri/polyhaven_1k as they are. Every reader reads the same files
in one process, in turn, --repeats times (alternated, so that a busy machine slows all alike);
the best time is shown, and its ratio to OpenImageIO in bands, the reader the command line used
before. Each reader's image is compared bit for bit with OpenImageIO's.
"""

import argparse
import glob
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench_end_to_end import SOURCE, benchmark_probe  # noqa: E402
from machine import load_average, machine_report  # noqa: E402

from addon.core.parallel import limit_threads, thread_count  # noqa: E402
from addon.core.radiance import read_radiance  # noqa: E402

BASELINE = "OpenImageIO, bands, all cores"


def openimageio_reader(bands, threads):
    """OpenImageIO's ImageInput with its thread pool at ``threads`` (0: all cores), the image read
    whole or in bands of 64 scanlines into a preallocated float32 image."""
    import OpenImageIO

    def read(path):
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
        before = thread_count()
        limit_threads(threads)
        try:
            return read_radiance(path)
        finally:
            limit_threads(before)

    return read


def opencv(path):
    import cv2

    return cv2.imread(path, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR)[:, :, ::-1]


def imagecodecs_reader(path):
    import imagecodecs

    with open(path, "rb") as handle:
        return imagecodecs.rgbe_decode(handle.read())


def readers():
    found = {BASELINE: openimageio_reader(True, 0), "OpenImageIO, bands, 1 thread": openimageio_reader(True, 1),
             "OpenImageIO, whole, all cores": openimageio_reader(False, 0),
             "OpenImageIO, whole, 1 thread": openimageio_reader(False, 1)}
    found.update({f"ours, {threads} thread{'s' if threads > 1 else ''}": ours(threads)
                  for threads in range(1, thread_count() + 1)})
    for name, module, reader in (("OpenCV", "cv2", opencv), ("imagecodecs", "imagecodecs", imagecodecs_reader)):
        try:
            __import__(module)
        except ImportError:
            continue
        found[name] = reader
    return found


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="*", default=[8192], help="widths of the upsampled Grace")
    parser.add_argument("--repeats", type=int, default=5, help="alternated reads of each file by each reader")
    parser.add_argument("--no-1k", action="store_true", help="leave out ../shared/hdri/polyhaven_1k")
    arguments = parser.parse_args()
    files = [benchmark_probe(size, "hdr") for size in arguments.sizes]
    if not arguments.no_1k:
        files += sorted(glob.glob(os.path.join(os.path.dirname(os.path.dirname(SOURCE)), "polyhaven_1k", "*.hdr")))
    found = readers()
    loads = [load_average()]
    identical = {name: all(np.array_equal(reader(path), found[BASELINE](path)) for path in files)
                 for name, reader in found.items()}
    best = {(name, path): float("inf") for name in found for path in files}
    for _ in range(arguments.repeats):
        for path in files:
            for name, reader in found.items():
                started = time.perf_counter()
                reader(path)
                best[name, path] = min(best[name, path], time.perf_counter() - started)
        loads.append(load_average())
    groups = [("8K" if size == 8192 else f"{size}", [path]) for size, path in zip(arguments.sizes, files)]
    if len(files) > len(arguments.sizes):
        groups.append((f"{len(files) - len(arguments.sizes)} 1K files, together", files[len(arguments.sizes):]))
    print(machine_report(loads))
    print(f"best of {arguments.repeats} alternated reads, seconds (ratio to {BASELINE})\n")
    print("| reader | " + " | ".join(name for name, _ in groups) + " | same float32 values as OpenImageIO |")
    print("|---|" + "---|" * len(groups) + "---|")
    for name in found:
        cells = []
        for _, paths in groups:
            seconds = sum(best[name, path] for path in paths)
            baseline = sum(best[BASELINE, path] for path in paths)
            cells.append(f"{seconds:.3f} ({seconds / baseline:.2f})")
        print(f"| {name} | " + " | ".join(cells) + f" | {'yes' if identical[name] else 'no'} |")


if __name__ == "__main__":
    main()
