"""Spreading large NumPy work over the CPU's cores with threads (NumPy releases the GIL)."""

import os
from concurrent.futures import ThreadPoolExecutor

MAX_THREADS = 8
_threads = max(1, min(MAX_THREADS, os.cpu_count() or 1))


def thread_count():
    """How many threads the core's large NumPy work uses: the CPU's cores (at most 8), or a limit set
    with limit_threads."""
    return _threads


def limit_threads(count):
    """Use ``count`` threads from now on: a cluster worker's share of its machine's cores, so that
    workers on one machine do not fight over them."""
    global _threads
    _threads = max(1, min(MAX_THREADS, int(count)))


def in_threads(function, items):
    """``[function(item) for item in items]``, run on up to thread_count() threads, order kept."""
    items = list(items)
    if _threads == 1 or len(items) < 2:
        return [function(item) for item in items]
    with ThreadPoolExecutor(_threads) as pool:
        return list(pool.map(function, items))


def bands(length, parts=None):
    """Split range(length) into up to ``parts`` (default thread_count()) contiguous slices of nearly equal size."""
    parts = parts or _threads
    edges = [length * k // parts for k in range(parts + 1)]
    return [slice(a, b) for a, b in zip(edges, edges[1:]) if b > a]
