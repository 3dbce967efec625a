"""The model table (``edge-models``): parameters, MACs, activation memory and torch latency
per setup, and the seeded inputs every measurement of a network uses.

Tested by ``tests/models/test_summary.py`` and ``tests/cli/test_models.py``.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import torch
from torch import nn

from edge.errors import ConfigError
from edge.model_config import (
    SETUP_NAMES,
    ModelConfig,
    backbone_name,
    load_model_config,
    setup_overrides,
)
from edge.models.counting import OpCount, count_forward

__all__ = ["PartRow", "SummaryRow", "format_parts", "format_report", "format_summary",
           "seeded_inputs", "summarise", "time_forward"]


@dataclasses.dataclass
class PartRow:
    """Cost of one part of a model (an encoder, a fusion point, the decoder)."""

    name: str
    params: int
    macs: int
    bytes_moved: int


@dataclasses.dataclass
class SummaryRow:
    """One line of the model table."""

    setup: str
    backbone: str
    description: str
    height: int
    width: int
    params: int
    macs: int
    bytes_moved: int
    peak_activation_bytes: int
    latency_ms: float | None
    parts: list[PartRow]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def seeded_inputs(cfg: ModelConfig, seed: int = 0, batch: int = 1
                  ) -> tuple[torch.Tensor, torch.Tensor]:
    """rgb (batch, 3, H, W) and second (batch, c, H, W) float32, standard normal from
    ``seed``, at the config's input size (what the model table and the profiler time)."""
    g = torch.Generator().manual_seed(seed)
    h, w = cfg.input_height, cfg.input_width
    return (torch.randn(batch, 3, h, w, generator=g),
            torch.randn(batch, cfg.second_channels, h, w, generator=g))


def time_forward(model: nn.Module, inputs: Sequence[torch.Tensor], *, warmup: int = 2,
                 iters: int = 5) -> list[float]:
    """Wall-clock latencies (ms) of ``iters`` no-grad forwards after ``warmup``
    (:func:`edge.models.torch_runner.timed_forward`, synchronised on CUDA)."""
    from edge.models.torch_runner import timed_forward

    times = [timed_forward(model, inputs)[1] for _ in range(warmup + iters)]
    return times[warmup:]


def _part_rows(model: nn.Module, counts: Mapping[str, OpCount]) -> list[PartRow]:
    rows = []
    parts = model.parts() if hasattr(model, "parts") else {}
    for name, modules in parts.items():
        params = sum(p.numel() for m in modules for p in m.parameters())
        c = counts.get(name, OpCount())
        rows.append(PartRow(name, params, c.macs, c.bytes_moved))
    if "other" in counts:
        c = counts["other"]
        rows.append(PartRow("other", 0, c.macs, c.bytes_moved))
    return rows


def summarise(setups: Iterable[str] = SETUP_NAMES, *, height: int = 320, width: int = 480,
              overrides: Mapping[str, Any] | None = None, latency: bool = True,
              warmup: int = 2, iters: int = 5, threads: int | None = None,
              progress: bool = False) -> list[SummaryRow]:
    """Build every setup and measure it.

    Args:
        setups: setup names or config paths.
        height, width: input size (multiples of 32).
        overrides: config overrides applied to every setup (``{"depth": 18}``;
            FuseNet setups ignore ``depth``).
        latency: also time torch eager forwards (batch 1, CPU).
        warmup, iters: timing runs; the median is reported.
        threads: torch intra-op threads (default: torch's).
        progress: show a progress bar on stderr.

    Returns:
        One :class:`SummaryRow` per setup, in order.

    Raises:
        ConfigError: no setup, an unknown one, a bad override or timing count
            (before any work).
    """
    from edge.models import build_model

    names = list(setups)
    if not names:
        raise ConfigError("--setups is empty; name at least one setup, e.g. --setups A,E")
    if iters < 1 or warmup < 0:
        raise ConfigError("--iters must be >= 1 and --warmup >= 0")
    if threads:
        torch.set_num_threads(threads)
    for name in names:
        load_model_config(name)                                  # fail before work
    rows = []
    iterator: Iterable[str] = names
    if progress:
        from tqdm import tqdm

        iterator = tqdm(names, desc="setups", unit="setup")
    for name in iterator:
        model = build_model(name, **setup_overrides(name, overrides, input_height=height,
                                                    input_width=width)).eval()
        torch.manual_seed(0)
        inputs = seeded_inputs(model.config)
        counts = count_forward(model, inputs)
        total = counts.total
        lat = statistics.median(time_forward(model, inputs, warmup=warmup, iters=iters)) \
            if latency else None
        cfg = model.config
        rows.append(SummaryRow(
            setup=cfg.setup, backbone=backbone_name(cfg), description=cfg.description,
            height=height, width=width,
            params=sum(p.numel() for p in model.parameters()), macs=total.macs,
            bytes_moved=total.bytes_moved,
            peak_activation_bytes=counts.peak_activation_bytes, latency_ms=lat,
            parts=_part_rows(model, counts.parts)))
        del model
    return rows


def format_summary(rows: Sequence[SummaryRow]) -> str:
    """Markdown table of the rows, with latency ratios to setup A when present."""
    base = next((r.latency_ms for r in rows if r.setup == "A" and r.latency_ms), None)
    head = ("| setup | backbone | fusion | params (M) | GMACs | moved (GB) | peak act. (MB) "
            "| torch ms | / A |")
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lat = f"{r.latency_ms:.1f}" if r.latency_ms is not None else "-"
        ratio = f"{r.latency_ms / base:.3f}" if base and r.latency_ms else "-"
        lines.append(f"| {r.setup} | {r.backbone} | {r.description} | {r.params / 1e6:.1f} | "
                     f"{r.macs / 1e9:.2f} | {r.bytes_moved / 1e9:.2f} | "
                     f"{r.peak_activation_bytes / 1e6:.0f} | {lat} | {ratio} |")
    return "\n".join(lines)


def format_parts(row: SummaryRow) -> str:
    """Markdown table of one setup's per-part parameters, MACs and bytes moved."""
    lines = [f"{row.setup} at {row.height}x{row.width}:",
             "| part | params (M) | GMACs | moved (MB) |", "|---|---:|---:|---:|"]
    for p in row.parts:
        lines.append(f"| {p.name} | {p.params / 1e6:.3f} | {p.macs / 1e9:.3f} | "
                     f"{p.bytes_moved / 1e6:.1f} |")
    return "\n".join(lines)


def format_report(rows: Sequence[SummaryRow], *, parts: bool = False,
                  as_json: bool = False) -> str:
    """What ``edge-models`` prints: the table (and each setup's parts), or the rows as JSON."""
    if as_json:
        return json.dumps([r.to_dict() for r in rows], indent=2) + "\n"
    text = format_summary(rows) + "\n"
    if parts:
        text += "".join("\n" + format_parts(r) + "\n" for r in rows)
    return text
