"""Latency statistics, spread and the pairwise order verdicts."""

from __future__ import annotations

import statistics

import numpy as np
import pytest

from edge.profile import latency_stats, order_verdict, relative_spread


def test_latency_stats_against_numpy():
    x = [12.0, 10.0, 11.0, 30.0, 10.5, 10.2, 10.8, 11.5, 10.1, 10.9]
    s = latency_stats(x)
    assert s.n == 10 and s.min_ms == 10.0
    assert s.median_ms == pytest.approx(statistics.median(x))
    assert s.p90_ms == pytest.approx(np.percentile(x, 90))
    assert s.p99_ms == pytest.approx(np.percentile(x, 99))
    assert s.std_ms == pytest.approx(statistics.stdev(x))
    assert s.fps == pytest.approx(1000.0 / statistics.median(x))
    assert s.jitter == pytest.approx((np.percentile(x, 90) - 10.0) / statistics.median(x))
    one = latency_stats([5.0])
    assert one.std_ms == 0.0 and one.p99_ms == 5.0


def test_relative_spread():
    assert relative_spread([100.0, 104.0, 102.0]) == pytest.approx(4.0 / 102.0)
    assert relative_spread([100.0]) is None


def test_order_verdicts():
    v = order_verdict("A", "E", [10.0, 10.0, 10.0, 10.0], [11.0, 11.5, 11.2, 10.9])
    assert v.verdict == "holds" and v.rounds_agree == 4 and v.ratio_median < 1
    v = order_verdict("D", "E", [12.0, 12.0, 12.0, 12.0], [11.0, 11.5, 11.2, 10.9])
    assert v.verdict == "reversed" and v.ratio_median > 1
    v = order_verdict("C", "D", [10.0, 12.0, 10.0, 12.0], [11.0, 11.0, 11.0, 11.0])
    assert v.verdict == "unclear" and v.rounds == 4
