"""edge-profile's library: latency per fusion strategy and the runtime / eta trade-off.

Public API: :func:`profile_setups` (measure), :func:`write_report` (``profile.md``,
``profile.csv``, ``profile_parts.csv``, ``profile.json``, ``eta.png``),
:func:`paper_reference` (the paper's Tab. I as data), :func:`read_metrics` /
:func:`miou_by_setup` (edge-eval metrics files), :func:`eta`.

Imports torch (the torch backend and the MAC counts need it) and, for the
ONNX Runtime backend only, ``export``; never imported by ``edge.runtime``.
"""

from __future__ import annotations

from edge.profile.analysis import PairVerdict, eta, eta_note, order_verdict
from edge.profile.memory import MemoryReading
from edge.profile.metrics import MetricsEntry, miou_by_setup, read_metrics
from edge.profile.profiler import (
    BACKENDS,
    DEVICES,
    PAPER_SETUPS,
    BackendResult,
    ProfileOptions,
    ProfileReport,
    SetupResult,
    profile_setups,
)
from edge.profile.reference import REFERENCE_FILE, ReferenceRow, ReferenceTable, paper_reference
from edge.profile.report import format_markdown, report_json, write_report
from edge.profile.stats import LatencyStats, latency_stats, relative_spread

__all__ = [
    "BACKENDS",
    "DEVICES",
    "PAPER_SETUPS",
    "REFERENCE_FILE",
    "BackendResult",
    "LatencyStats",
    "MemoryReading",
    "MetricsEntry",
    "PairVerdict",
    "ProfileOptions",
    "ProfileReport",
    "ReferenceRow",
    "ReferenceTable",
    "SetupResult",
    "eta",
    "eta_note",
    "format_markdown",
    "latency_stats",
    "miou_by_setup",
    "order_verdict",
    "paper_reference",
    "profile_setups",
    "read_metrics",
    "relative_spread",
    "report_json",
    "write_report",
]
