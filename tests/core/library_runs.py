"""Small probes and an in-process extract-many for the extract-many tests."""

import hashlib
import io

import numpy as np

from addon.extract_many import build_parser, run
from tests.exr_files import write_exr


def small_probe(path, spot, brightness=400.0):
    """A 16 x 32 EXR (512 pixels) with one bright pixel at ``spot``; its sha256."""
    sky = np.full((16, 32, 3), 0.25, np.float32)
    sky[spot] = brightness
    path.parent.mkdir(parents=True, exist_ok=True)
    write_exr(path, sky)
    return hashlib.sha256(path.read_bytes()).hexdigest()


def extract(*arguments):
    """extract-many in this process: (exit status, what it printed)."""
    stream = io.StringIO()
    return run(build_parser().parse_args([str(argument) for argument in arguments]), stream=stream), stream.getvalue()
