"""Latency statistics and run-to-run spread (pure numpy, no torch)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["LatencyStats", "latency_stats", "relative_spread"]


@dataclasses.dataclass(frozen=True)
class LatencyStats:
    """Summary of latency samples, all in milliseconds except ``n``, ``fps`` and ``jitter``.

    Attributes:
        n: number of samples.
        min_ms, median_ms, mean_ms: the usual.
        p90_ms, p99_ms: percentiles (linear interpolation, ``numpy.percentile``).
        std_ms: sample standard deviation (ddof=1; 0 for one sample).
        fps: frames per second at the median latency, 1000 / median_ms.
        jitter: (p90 - min) / median, the within-run dispersion (a fraction).
    """

    n: int
    min_ms: float
    median_ms: float
    mean_ms: float
    p90_ms: float
    p99_ms: float
    std_ms: float
    fps: float
    jitter: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def latency_stats(samples_ms: Sequence[float]) -> LatencyStats:
    """Statistics of latency samples.

    Args:
        samples_ms: (n,) wall times in milliseconds, n >= 1.

    Raises:
        ValueError: no samples (a bug in the caller: the CLI checks ``--iters >= 1``).
    """
    x = np.asarray(samples_ms, dtype=np.float64)
    if x.size == 0:
        raise ValueError("latency_stats needs at least one sample")
    median = float(np.median(x))
    p90, p99 = (float(v) for v in np.percentile(x, [90, 99]))
    return LatencyStats(
        n=int(x.size), min_ms=float(x.min()), median_ms=median, mean_ms=float(x.mean()),
        p90_ms=p90, p99_ms=p99, std_ms=float(x.std(ddof=1)) if x.size > 1 else 0.0,
        fps=1e3 / median if median > 0 else float("inf"),
        jitter=(p90 - float(x.min())) / median if median > 0 else 0.0)


def relative_spread(values: Sequence[float]) -> float | None:
    """(max - min) / median of ``values`` (e.g. per-repeat medians); None for < 2 values."""
    x = np.asarray(values, dtype=np.float64)
    if x.size < 2:
        return None
    median = float(np.median(x))
    return float((x.max() - x.min()) / median) if median > 0 else None
