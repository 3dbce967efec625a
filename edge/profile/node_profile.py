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
unprofiled run. :func:`conv_macs` gives each convolution's multiply-accumulates
from its profiled output shape and its weight in :func:`optimised_graph`, so a
node's GMAC/s can stand beside the machine's peak
(:mod:`edge.profile.roofline`).

Tested by ``tests/profile/test_node_profile.py`` (a two-node model: both nodes
found, op types of the optimised graph, times positive and summing to about
the run's wall time; a plain and a grouped convolution's MACs against their
closed form).
"""

from __future__ import annotations

import collections
import dataclasses
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NodeTime", "by_op", "conv_macs", "node_times", "optimised_graph"]


@dataclasses.dataclass(frozen=True)
class NodeTime:
    """One node of the optimised graph: its name, op type, mean time per run (ms) and
    its first output's shape as the profiler saw it (None when not recorded)."""

    name: str
    op_type: str
    ms: float
    output_shape: tuple[int, ...] | None = None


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
    shape: dict[str, tuple[int, ...] | None] = {}
    for run in kept:
        for ev in run:
            name = ev["name"][: -len("_kernel_time")]
            total[name] += ev["dur"] / 1e3
            args = ev.get("args", {})
            kind[name] = args.get("op_name", "?")
            shape[name] = _first_shape(args.get("output_type_shape"))
    n = max(len(kept), 1)
    return sorted((NodeTime(k, kind[k], v / n, shape[k]) for k, v in total.items()),
                  key=lambda t: -t.ms)


def _first_shape(typed: Any) -> tuple[int, ...] | None:
    """The first shape of the profiler's ``[{"float": [1, 64, 80, 120]}, ...]``."""
    if not typed or not isinstance(typed[0], dict) or not typed[0]:
        return None
    dims = next(iter(typed[0].values()))
    return tuple(int(d) for d in dims) if isinstance(dims, list) else None


def optimised_graph(model: str | os.PathLike[str], threads: int | None) -> Any:
    """The ``onnx.GraphProto`` ONNX Runtime runs on the CPU: the graph a
    :func:`edge.runtime.create_session` session (its options, the model's own
    session config, the dfm library) optimised, as ORT writes it out; initialisers
    carry their dims, not their data."""
    import onnx

    from edge.runtime import create_session

    with tempfile.TemporaryDirectory(prefix="dfm_opt.") as tmp:
        path = Path(tmp) / "opt.onnx"
        create_session(model, providers=["CPUExecutionProvider"], threads=threads,
                       save_optimised=path)
        # the weights ORT wrote out are not needed (nor always found), only their dims
        return onnx.load(str(path), load_external_data=False).graph


#: The weight's input index per convolution op type of an optimised CPU graph (an NCHWc
#: convolution keeps the op type "Conv" in its own domain).
_CONV_WEIGHT = {"Conv": 1, "FusedConv": 1, "ConvInteger": 1, "QLinearConv": 3,
                "NhwcQLinearConv": 3}


def conv_macs(graph: Any, times: Sequence[NodeTime]) -> dict[str, int]:
    """Multiply-accumulates per run of every convolution among ``times``.

    A node's MACs are the product of its profiled output shape and of its
    weight's dims but the first (C / groups x kh x kw): the shapes ORT runs,
    so an NCHWc convolution's padding of the channels to its block is counted
    as the work it is. Nodes without an output shape or a weight initialiser
    of 4 dims are left out, and so are ConvTranspose (an FP32 graph's upsampling;
    its work follows its input's size, not its output's) and the dfm op.

    Args:
        graph: :func:`optimised_graph` of the profiled model.
        times: :func:`node_times` of it.

    Returns:
        node name -> MACs (int).
    """
    dims = {init.name: list(init.dims) for init in graph.initializer}
    weight = {n.name: n.input[_CONV_WEIGHT[n.op_type]] for n in graph.node
              if n.op_type in _CONV_WEIGHT and len(n.input) > _CONV_WEIGHT[n.op_type]}
    out = {}
    for t in times:
        w = dims.get(weight.get(t.name, ""), [])
        if t.output_shape and len(w) == 4:
            out[t.name] = int(np.prod(t.output_shape)) * int(np.prod(w[1:]))
    return out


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
