"""edge.timing.median_ms: warm-up calls untimed, the median of the timed ones in ms."""

from __future__ import annotations

import time

from edge.timing import median_ms


def test_calls_warmup_plus_iters_and_reports_milliseconds():
    calls = []
    assert median_ms(lambda: calls.append(1), 5, warmup=3) >= 0.0
    assert len(calls) == 8
    # the first (warm-up) call is the slow one: the median of the timed calls never sees it
    slow = iter([0.2] + [0.005] * 3)
    ms = median_ms(lambda: time.sleep(next(slow)), 3)
    assert 5.0 <= ms < 200.0
