"""Timing helper shared by the benchmark scripts (run them as ``python tests/benchmarks/bm_*.py``)."""
from __future__ import annotations

import time


def timeit(fn, repeat: int, warmup: int = 2) -> float:
    """Mean wall time (seconds) of ``fn()`` over ``repeat`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t0) / repeat
