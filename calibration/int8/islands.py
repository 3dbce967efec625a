"""Float islands: the nodes an INT8 model keeps float (step 5 of :mod:`calibration.int8`).

Node names, and the keywords ``first`` (the convolutions reading the
network inputs), ``last`` (the (transposed) convolutions nearest the
logits) and ``generators`` (each DFM's kernel-generating branch: the nodes
whose only use is the ``dfm`` node's kernel input ``W``; found on the input
graph's dfm nodes, so a standard-form input has none). With
``cpu_speedups`` the graph first gets the exact rewrites and float rules of
:mod:`calibration.rewrites` (:func:`working_graph`). Tested by
``tests/calibration/test_int8.py``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

from calibration.int8.options import AUTO_LEVELS, EXCLUDE_KEYWORDS, Int8Options
from edge.errors import ConfigError

__all__ = ["WorkingGraph", "exclusion_levels", "exclusion_nodes", "working_graph"]


@dataclasses.dataclass
class WorkingGraph:
    """The graph the job calibrates and quantises, and what the CPU measures changed.

    Attributes:
        model: the input graph, rewritten with ``cpu_speedups`` (else the input itself).
        replaced: ConvTranspose node name -> (conv, last shuffle node) names of the rewrite.
        speedups: ``{"convtranspose_to_shuffle": [...], "folded_norms": [...],
            "global_pools": [...], "float_nodes": [...]}`` with ``cpu_speedups``, and
            ``"signed_operands": [...]`` with ``signed_matmul`` (else empty).
    """

    model: Any
    replaced: dict[str, tuple[str, str]]
    speedups: dict[str, Any]

    @property
    def rewritten(self) -> bool:
        """Whether :attr:`model` differs from the input graph (rules 1, 5 and 6)."""
        return bool(self.replaced or self.speedups.get("folded_norms")
                    or self.speedups.get("global_pools"))

    @property
    def float_nodes(self) -> list[str]:
        """The nodes the CPU rules keep float whatever the exclusion level (rules 2 and 3
        of :mod:`calibration.rewrites`; a level's float convolutions add the MaxPools after
        them, :func:`calibration.rewrites.pools_after_float`)."""
        return list(self.speedups.get("float_nodes", []))

    @property
    def signed_operands(self) -> list[str]:
        """The tensors quantised as symmetric int8 (rule 4 of :mod:`calibration.rewrites`)."""
        return list(self.speedups.get("signed_operands", []))


def working_graph(proto: Any, opts: Int8Options) -> WorkingGraph:
    """``proto`` with the CPU measures of :mod:`calibration.rewrites` when ``cpu_speedups``
    (rule 4's operands with ``signed_matmul``; rules 1 and 5 keep the tensor names)."""
    from calibration.rewrites import (
        convtranspose_to_shuffle,
        cpu_float_nodes,
        fold_mixture_norm,
        mean_to_global_pool,
        signed_operands,
    )

    signed = {"signed_operands": signed_operands(proto)} if opts.signed_matmul else {}
    if not opts.cpu_speedups:
        return WorkingGraph(proto, {}, signed)
    rewrite = convtranspose_to_shuffle(proto)
    folded = fold_mixture_norm(rewrite.model)
    pooled = mean_to_global_pool(folded.model)
    return WorkingGraph(pooled.model, rewrite.replaced,
                        {"convtranspose_to_shuffle": sorted(rewrite.replaced),
                         "folded_norms": sorted(folded.replaced),
                         "global_pools": sorted(pooled.replaced),
                         "float_nodes": cpu_float_nodes(pooled.model), **signed})


def exclusion_levels(graph: WorkingGraph, exclude: Sequence[str]
                     ) -> tuple[tuple[str, ...], ...]:
    """The exclusion levels to try: :data:`AUTO_LEVELS` for ``("auto",)``, else ``exclude``
    (a rewritten ConvTranspose named by its conv's new name).

    Raises:
        ConfigError: an entry that is neither a keyword nor a node name (before any work).
    """
    renamed = {k: v[0] for k, v in graph.replaced.items()}
    levels = (AUTO_LEVELS if exclude == ("auto",)
              else (tuple(renamed.get(k, k) for k in exclude),))
    for level in levels:
        exclusion_nodes(graph.model, level)       # unknown names fail before any work
    return levels


def _consumers(graph: Any) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for node in graph.node:
        for name in node.input:
            out.setdefault(name, []).append(node)
    return out


def exclusion_nodes(model: Any, keywords: Sequence[str]) -> list[str]:
    """Node names of the float islands named by ``keywords`` (and literal node names).

    Args:
        model: the graph the names must exist in (custom graph or twin).
        keywords: ``first``, ``last``, ``generators`` and / or node names.

    Raises:
        ConfigError: an entry that is neither a keyword nor a node name.
    """
    from calibration.twin import dfm_nodes

    graph = model.graph
    nodes = {n.name: n for n in graph.node}
    producer = {o: n for n in graph.node for o in n.output}
    consumers = _consumers(graph)
    conv_like = ("Conv", "ConvTranspose")
    picked: list[str] = []
    for key in keywords:
        if key == "first":
            inputs = {i.name for i in graph.input}
            picked += [n.name for n in graph.node
                       if n.op_type in conv_like and any(i in inputs for i in n.input)]
        elif key == "last":
            frontier = [producer[o.name] for o in graph.output if o.name in producer]
            seen: set[str] = set()
            while frontier:
                node = frontier.pop()
                if node.name in seen:
                    continue
                seen.add(node.name)
                if node.op_type in conv_like:
                    picked.append(node.name)
                    continue
                frontier += [producer[i] for i in node.input if i in producer]
        elif key == "generators":
            for dfm in dfm_nodes(model):
                # walk back from the kernel input W while a node's outputs feed only the cone
                cone: list[str] = []
                members = {dfm.name}
                frontier = [producer[dfm.input[1]]] if dfm.input[1] in producer else []
                while frontier:
                    node = frontier.pop()
                    users = [u for o in node.output for u in consumers.get(o, [])]
                    if node.name in members or any(u.name not in members for u in users):
                        continue
                    members.add(node.name)
                    cone.append(node.name)
                    frontier += [producer[i] for i in node.input if i in producer]
                picked += cone
        elif key in nodes:
            picked.append(key)
        else:
            words = ", ".join(EXCLUDE_KEYWORDS)
            raise ConfigError(f"--exclude {key!r} is neither a keyword ({words}, auto) nor a "
                              f"node of the model; list node names with "
                              f"python -c \"import onnx; print([n.name for n in "
                              f"onnx.load('MODEL').graph.node])\"")
    return list(dict.fromkeys(picked))
