"""Where an ONNX Runtime session's time goes: per-node times from ORT's own profiler.

:func:`node_times` runs a model ``runs`` times in a session with
``enable_profiling`` (the same options as :func:`edge.runtime.create_session`:
ORT_ENABLE_ALL, the dfm library where the model needs it), reads the Chrome
trace ORT writes (events of category ``Node`` whose name ends in
``_kernel_time``; ``dur`` in microseconds, ``args.op_name`` the op type of the
*optimised* graph: ``QLinearConv``, ``FusedConv``, ``DynamicChannelwiseConv``
...) and returns the mean time per run of every node, in milliseconds.
:func:`by_op` sums them per op type. The profiler's own overhead is a few
microseconds per node, so per-node figures add up to slightly more than an
unprofiled run.

Tested by ``tests/profile/test_node_profile.py`` (a two-node model: both nodes
found, op types of the optimised graph, times positive and summing to about
the run's wall time).
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = ["NodeTime", "by_op", "node_times"]


@dataclasses.dataclass(frozen=True)
class NodeTime:
    """One node of the optimised graph: its name, op type and mean time per run (ms)."""

    name: str
    op_type: str
    ms: float


def node_times(model: str | os.PathLike[str], feed: Mapping[str, np.ndarray], *,
               threads: int | None, runs: int = 5, warmup: int = 2) -> list[NodeTime]:
    """Mean per-run kernel time of every node (module docstring), slowest first.

    Args:
        model: ``.onnx`` file.
        feed: input name -> array.
        threads: intra-op threads (None: ORT's default).
        runs: profiled runs; warmup: runs before profiling starts (not counted:
            ORT's profiler records from the session's start, so the warm-up
            runs are dropped by their run index).
    """
    from edge.runtime import create_session

    with tempfile.TemporaryDirectory(prefix="dfm_nodes.") as tmp:
        session = create_session(model, threads=threads,
                                 profile_prefix=str(Path(tmp) / "ort"))
        for _ in range(warmup + runs):
            session.run(None, dict(feed))
        trace = Path(session.end_profiling())
        events = json.loads(trace.read_text(encoding="utf-8"))
    per_run = _node_events_by_run(events)
    kept = per_run[warmup:] if len(per_run) > warmup else per_run
    total: dict[str, float] = collections.defaultdict(float)
    kind: dict[str, str] = {}
    for run in kept:
        for ev in run:
            name = ev["name"][: -len("_kernel_time")]
            total[name] += ev["dur"] / 1e3
            kind[name] = ev.get("args", {}).get("op_name", "?")
    n = max(len(kept), 1)
    return sorted((NodeTime(k, kind[k], v / n) for k, v in total.items()),
                  key=lambda t: -t.ms)


def _node_events_by_run(events: Sequence[dict]) -> list[list[dict]]:
    """Node kernel events grouped by run: ORT emits each run's node events, then its
    ``model_run`` event spanning them; a run's nodes are those before its end."""
    runs: list[list[dict]] = []
    current: list[dict] = []
    for ev in events:
        if ev.get("cat") == "Node" and ev.get("name", "").endswith("_kernel_time"):
            current.append(ev)
        elif ev.get("cat") == "Session" and ev.get("name") == "model_run":
            runs.append(current)
            current = []
    return runs


def by_op(times: Sequence[NodeTime]) -> list[tuple[str, int, float]]:
    """(op type, node count, total ms per run), slowest op type first."""
    acc: dict[str, list[float]] = collections.defaultdict(list)
    for t in times:
        acc[t.op_type].append(t.ms)
    return sorted(((k, len(v), sum(v)) for k, v in acc.items()), key=lambda r: -r[2])
