"""The same probe and settings give the same bytes, in every format, whatever the thread count: reruns,
resumed runs and cluster runs are then byte-identical."""

import hashlib
import os
import subprocess
import sys

import numpy as np
import pytest

from addon.core.light_formats import FORMATS, format_of_suffix
from addon.core.light_list import light_list_document
from addon.core.pipeline import derive_world, world_lights
from addon.core.world_mix import MapSource
from tests.conftest import REPO
from tests.exr_files import write_exr

OUTPUTS = ["lights.json", "lights.usda", "lights.usdc", "lights.gltf", "lights.glb"]

# One process: the core's threads set to argv[1] (BLAS's by the environment), then every output written.
EXTRACT_WITH_THREADS = """
import sys
from addon.core.parallel import limit_threads
from addon.extract import main
limit_threads(int(sys.argv[1]))
probe, folder = sys.argv[2:4]
for name in sys.argv[4:]:
    assert main([probe, "-n", "64", "-o", f"{folder}/{name}"]) == 0
"""


def bright_probe(seed=21, height=512):
    pixels = np.random.default_rng(seed).random((height, 2 * height, 3), dtype=np.float32) ** 8
    pixels[height // 5, height // 3] = (4000.0, 3000.0, 900.0)
    return pixels


def test_every_output_is_the_same_bytes_with_1_2_and_3_threads_twice_each(tmp_path):
    assert {format_of_suffix(name) for name in OUTPUTS} == set(FORMATS)
    probe = write_exr(tmp_path / "probe.exr", bright_probe())
    digests = {}
    for threads in (1, 2, 3, 1, 2, 3):
        folder = tmp_path / f"run{len(digests)}"
        folder.mkdir()
        environment = {**os.environ, "OPENBLAS_NUM_THREADS": str(threads), "OMP_NUM_THREADS": str(threads),
                       "MKL_NUM_THREADS": str(threads)}
        result = subprocess.run([sys.executable, "-c", EXTRACT_WITH_THREADS, str(threads), probe, folder, *OUTPUTS],
                                cwd=REPO, capture_output=True, text=True, timeout=300, env=environment)
        assert result.returncode == 0, result.stderr
        digests[folder.name] = {name: hashlib.sha256((folder / name).read_bytes()).hexdigest() for name in OUTPUTS}
    first = next(iter(digests.values()))
    assert all(found == first for found in digests.values()), digests


@pytest.mark.parametrize("threads", [1, 2, 3, 4])
def test_the_light_list_is_the_same_bytes_on_any_number_of_threads(thread_limit, threads):
    """In this process, against one thread; three runs each, as a thread's finishing order varies."""
    radiance = bright_probe(seed=22)

    def light_list_bytes():
        made = world_lights(derive_world([MapSource(radiance, 1.0, np.eye(3))]), 256, "median-cut")
        document = light_list_document(made.light_set, "probe.exr", "00",
                                       extra={"irradiance_error": made.irradiance_error})
        return repr(document).encode()

    thread_limit(1)
    expected = light_list_bytes()
    thread_limit(threads)
    assert [light_list_bytes() for _ in range(3)] == [expected] * 3


def test_a_kept_world_gives_the_bytes_of_a_fresh_one_for_every_count_method_and_split():
    """The add-on's reruns reuse one DerivedWorld (its energy map and irradiance kept); each must give
    exactly the light list of a world derived afresh, in whatever order the settings come."""
    radiance = bright_probe(seed=23, height=128)
    kept = derive_world([MapSource(radiance, 2.5, np.eye(3))], keep=True)

    def light_list_bytes(world, count, method, split):
        made = world_lights(world, count, method, horizon_split=split)
        document = light_list_document(made.light_set, "probe.exr", "00",
                                       extra={"irradiance_error": made.irradiance_error})
        return repr(document).encode()

    for count, method, split in [(64, "median-cut", False), (16, "variance", False), (256, "median-cut", True),
                                 (16, "median-cut", False), (32, "variance", True)]:
        fresh = derive_world([MapSource(radiance.copy(), 2.5, np.eye(3))])
        assert light_list_bytes(kept, count, method, split) == light_list_bytes(fresh, count, method, split)
        assert fresh.energy_map is None and fresh.probe_irradiance is None  # nothing kept without keep
    assert kept.energy_map is not None and kept.probe_irradiance is not None
    remembered = sum(cumulative.nbytes for cumulative in kept.energy_map.cumulatives.values())
    assert remembered > 0  # the median cut's cumulative energies
    assert kept.nbytes == radiance.nbytes + radiance[:, :, 0].nbytes + remembered  # and the float32 energy


def test_a_rerun_with_the_same_settings_is_given_the_last_lights_without_cutting_again(monkeypatch):
    from addon.core import pipeline

    kept = derive_world([MapSource(bright_probe(seed=24, height=32), 1.0, np.eye(3))], keep=True)
    first = world_lights(kept, 16, "median-cut")
    monkeypatch.setattr(pipeline, "extract_lights", lambda *args, **kwargs: pytest.fail("cut again"))
    assert world_lights(kept, 16, "median-cut") is first
    with pytest.raises(pytest.fail.Exception):
        world_lights(kept, 16, "median-cut", horizon_split=True)  # other settings: other lights
