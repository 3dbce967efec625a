"""Wall-clock timing of a callable for benchmarks and export reports (no torch)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

__all__ = ["median_ms"]


def median_ms(fn: Callable[[], object], iters: int, warmup: int = 1) -> float:
    """Median wall time of ``iters`` calls of ``fn`` after ``warmup`` untimed calls, ms.

    Synchronises nothing: a CUDA caller times its own synchronisation into ``fn``.
    """
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(iters):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)
