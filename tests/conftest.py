"""Shared test setup: where ../shared/hdri is (and the switch that hides it), Hypothesis profiles.

MEDIAN_CUT_LIGHTS_NO_SHARED=1 makes every test that needs ../shared/hdri skip, as on a machine
without it; the core's correctness must not depend on those probes (benchmarks/mutation_score.py
measures the core's mutation score that way). HYPOTHESIS_PROFILE=mutation runs every property
test on a fixed sequence of examples, so a mutation run is repeatable.
"""

import os

import pytest
from hypothesis import HealthCheck, settings

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED_HIDDEN = os.environ.get("MEDIAN_CUT_LIGHTS_NO_SHARED", "") not in ("", "0")
SHARED_HDRI = os.path.join(os.path.dirname(REPO), "shared", "hdri")

settings.register_profile("default", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("mutation", deadline=None, suppress_health_check=[HealthCheck.too_slow],
                          derandomize=True, database=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))


def shared_probe_path(relative):
    """Path of a probe in ../shared/hdri, or None where that folder is absent or hidden."""
    path = os.path.join(SHARED_HDRI, relative)
    return None if SHARED_HIDDEN or not os.path.exists(path) else path


@pytest.fixture
def shared_probe():
    """Path of a probe in ../shared/hdri, skipping the test where that folder is absent or hidden."""

    def find(relative):
        path = shared_probe_path(relative)
        if path is None:
            pytest.skip(f"{relative} not available (../shared/hdri absent or MEDIAN_CUT_LIGHTS_NO_SHARED set)")
        return path

    return find


@pytest.fixture
def thread_limit():
    """core.parallel.limit_threads for one test: the core's thread count is put back after it."""
    from addon.core.parallel import limit_threads, thread_count

    before = thread_count()
    yield limit_threads
    limit_threads(before)
