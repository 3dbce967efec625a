"""Write a profile: ``profile.md``, ``profile.csv``, ``profile_parts.csv``,
``profile.json`` and ``eta.png`` (all atomically).

``profile.md``'s first line is the noise verdict (a ``WARNING:`` line when the
spread exceeds the threshold). ``profile.json`` holds everything: options,
environment, every setup's resolved config, static costs per part and unit,
raw samples per repeat, statistics, ratios per round, eta and the pairwise
order analysis. Tested by ``tests/cli/test_profile.py``.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any

from edge.io import write_json_atomic, write_text_atomic
from edge.profile.plot import plot_eta
from edge.profile.results import ProfileReport, SetupResult

__all__ = ["CSV_FIELDS", "format_csv", "format_markdown", "format_parts_csv", "report_json",
           "write_report"]

#: Columns of ``profile.csv``, one row per setup and backend.
CSV_FIELDS: tuple[str, ...] = (
    "setup", "backend", "backbone", "fusion", "height", "width", "providers", "params",
    "macs", "bytes_moved", "peak_activation_bytes", "memory_kind", "peak_memory_bytes",
    "n", "min_ms", "median_ms", "mean_ms", "p90_ms", "p99_ms", "std_ms", "fps", "jitter",
    "repeat_spread", "ratio_to_a", "ratio_to_a_min", "ratio_to_a_max", "ratio_spread",
    "reference_runtime_ms", "reference_ratio_to_a", "miou", "miou_source", "eta",
    "eta_note", "reference_eta")

_BACKEND_NAMES = {"torch": "torch", "ort": "ORT"}


def _f(x: float | None, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{x:.1%}"


def _mb(x: int | None) -> str:
    return "-" if x is None else f"{x / 1e6:.0f}"


def _threads(n: int) -> str:
    return f"{n} thread" + ("" if n == 1 else "s")


def _environment_line(report: ProfileReport) -> str:
    env, o = report.environment, report.options
    parts = [f"{env['cpu']} ({env['usable_cores']} usable cores)"]
    if env.get("gpu"):
        parts.append(f"GPU {env['gpu']} (CUDA {env.get('cuda')})")
    if "torch" in o.backends:
        mode = "".join(s for s, on in ((", fp16", o.fp16), (", channels-last",
                                                             o.channels_last)) if on)
        parts.append(f"torch {env['torch']} eager on {o.device}{mode} "
                     f"({_threads(env['torch_threads'])})")
    if "ort" in o.backends:
        threads = _threads(o.threads) if o.threads else "default threads"
        providers = ", ".join(env.get("onnxruntime_providers") or [])
        parts.append(f"onnxruntime {env['onnxruntime']} ({providers}; {threads}; "
                     f"{o.resolved_form} form)")
    load = [v for v in (env.get("load_average_start"), env.get("load_average_end"))
            if v is not None]
    if load:
        parts.append("load average " + " -> ".join(f"{v:.1f}" for v in load))
    return "; ".join(parts)


def _provider_lines(report: ProfileReport) -> list[str]:
    """ONNX Runtime's resolved providers and options (one line), when ort ran."""
    for s in report.setups:
        settings = s.backends["ort"].provider_settings if "ort" in s.backends else None
        if settings:
            opts = "; ".join(f"{p}: " + ", ".join(f"{k}={v}" for k, v in o.items())
                             for p, o in settings["options"].items()) or "no options"
            notes = "".join(f" ({n})" for n in settings["notes"])
            return [f"ONNX Runtime providers: {', '.join(settings['providers'])}; "
                    f"{opts}{notes}.", ""]
    return []


def _intro(report: ProfileReport) -> list[str]:
    o = report.options
    dtype = "torch float16" if o.fp16 and o.device == "cuda" else "float32"
    return [report.first_line(), "",
            f"# edge-profile: latency per fusion strategy at {o.height}x{o.width}", "",
            f"Machine: {_environment_line(report)}.", "",
            *_provider_lines(report),
            f"Batch 1, {dtype}, seeded weights and input (seed {o.seed}); {o.warmup} warm-up "
            f"forwards, then {o.iters} rounds x {o.repeat} repeat(s), the setups interleaved "
            f"round-robin (one forward each per round). mIoU: {report.miou_label}.", ""]


def _latency_table(report: ProfileReport) -> list[str]:
    lines = ["## Latency", "",
             "| setup | fusion | backend | median ms | min | p90 | p99 | std | FPS | jitter "
             "| repeat spread | peak mem (MB) |",
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in report.setups:
        for b in report.options.backends:
            r = s.backends[b]
            st = r.stats
            lines.append(
                f"| {s.setup} | {s.description} | {_BACKEND_NAMES[b]} | {st.median_ms:.1f} | "
                f"{st.min_ms:.1f} | {st.p90_ms:.1f} | {st.p99_ms:.1f} | {st.std_ms:.1f} | "
                f"{st.fps:.2f} | {_pct(st.jitter)} | {_pct(r.spread)} | "
                f"{_mb(r.memory.peak_bytes)} |")
    return lines


def _eta_row(s: SetupResult, backends: list[str]) -> str:
    tot = s.costs.total
    row = [s.setup, s.backbone, s.description, f"{s.params / 1e6:.1f}",
           f"{tot.macs / 1e9:.2f}", f"{tot.bytes_moved / 1e9:.2f}"]
    for b in backends:
        r = s.backends[b]
        ratio = "-" if r.ratio_median is None else (
            f"{r.ratio_median:.3f} ({r.ratio_min:.2f}-{r.ratio_max:.2f})")
        row += [f"{r.stats.median_ms:.1f}", ratio]
    ref = s.reference
    row += [_f(ref.runtime_ms if ref else None, "g"), _f(s.reference_ratio, ".3f"),
            _f(s.miou, ".1f")]
    for b in backends:
        r = s.backends[b]
        cell = _f(r.eta, ".4f")
        if r.eta_note and r.eta_note != "baseline":
            cell += f" ({r.eta_note})"
        row.append(cell)
    row.append(_f(ref.eta if ref else None, ".2f"))
    return "| " + " | ".join(row) + " |"


def _eta_table(report: ProfileReport) -> list[str]:
    backends = list(report.options.backends)
    miou_head = ("reference mIoU %" if all(s.miou_source == "reference" for s in report.setups)
                 else "mIoU %")
    head = ["setup", "backbone", "fusion", "params (M)", "GMACs", "moved (GB)"]
    for b in backends:
        head += [f"{_BACKEND_NAMES[b]} ms", f"{_BACKEND_NAMES[b]} / A (range)"]
    gpu = report.reference.hardware.replace("NVIDIA GeForce ", "")
    head += [f"{gpu} ms", f"{gpu} / A", miou_head]
    head += [f"eta {_BACKEND_NAMES[b]}" for b in backends] + ["eta paper"]
    return (["", "## Runtime and eta against the paper", "",
             "| " + " | ".join(head) + " |",
             "|" + "|".join(["---"] * 3 + ["---:"] * (len(head) - 3)) + "|"]
            + [_eta_row(s, backends) for s in report.setups])


def _part_tables(report: ProfileReport) -> list[str]:
    """Torch per-part times and per-part work (empty without hooked torch forwards)."""
    if "torch" not in report.options.backends or \
            report.setups[0].backends["torch"].part_ms is None:
        return []
    parts = list(report.setups[0].costs.parts)
    if "other" not in parts:
        parts.append("other")
    names = [s.setup for s in report.setups]
    head = ["| part | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    lines = ["", f"## Where the time goes (torch, median of {report.options.part_iters} "
                 f"hooked forwards, ms)", "", *head]
    for p in [*parts, "total"]:
        cells = [_f(s.backends["torch"].part_ms.get(p), ".1f") for s in report.setups]
        label = "total (hooked forward)" if p == "total" else p
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += ["", "## Where the work goes (GMACs / MB moved per part, torch-eager ops)", "",
              *head]
    for p in parts:
        cells = []
        for s in report.setups:
            c = s.costs.parts.get(p)
            cells.append("-" if c is None else f"{c.macs / 1e9:.2f} / "
                                               f"{c.bytes_moved / 1e6:.0f}")
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    return lines


def _order_table(report: ProfileReport) -> list[str]:
    """The pairwise runtime order against the paper (empty without pairs)."""
    if not any(report.pairs.values()):
        return []
    backends = list(report.options.backends)
    lines = ["", "## Runtime order against the paper", "",
             "Per pair, the paper's order on the GTX 1080 Ti and whether it holds here "
             "(median of the per-round ratios; rounds agreeing).", "",
             "| pair (paper order) | paper ms | "
             + " | ".join(f"{_BACKEND_NAMES[b]} here" for b in backends) + " |",
             "|---|---|" + "---|" * len(backends)]
    ref = {s.setup: s.reference for s in report.setups}
    for k, v in enumerate(report.pairs[backends[0]]):
        cells = []
        for b in backends:
            p = report.pairs[b][k]
            cells.append(f"{p.verdict} ({p.ratio_median:.3f}x, {p.rounds_agree}/{p.rounds})")
        lines.append(f"| {v.first} < {v.second} | {ref[v.first].runtime_ms:g} < "
                     f"{ref[v.second].runtime_ms:g} | " + " | ".join(cells) + " |")
    notes = [(b, p) for b in backends for p in report.pairs[b] if p.explanation]
    if notes:
        lines += ["", "### Where the order differs", ""]
        lines += [f"- {_BACKEND_NAMES[b]}: {p.explanation}" for b, p in notes]
    else:
        lines += ["", "The paper's runtime order holds for every pair on every backend."]
    return lines


def _definitions(report: ProfileReport) -> list[str]:
    mem_kind = {r.memory.kind for s in report.setups for r in s.backends.values()}
    return ["", "## Definitions", "",
            "- median/min/p90/p99/std over all timed forwards of all repeats (ms); FPS = "
            "1000 / median; jitter = (p90 - min) / median within the run; repeat spread = "
            "(max - min) / median of the per-repeat medians.",
            "- X / A: the median over rounds of t_X / t_A, both from the same round-robin "
            "round (range: min-max over rounds); 1080 Ti / A from the paper's runtimes.",
            "- eta = (mIoU_X - mIoU_A) / (t_X - t_A) in %/ms with the medians of the same "
            "backend; eta paper as printed in the paper's Tab. I.",
            "- reference mIoU: the paper's mIoU (GMRP, trained weights, GTX 1080 Ti "
            "measurements) shown beside runtimes measured here; it is not measured by this "
            "run. Pass --miou with edge-eval metrics files to use measured mIoU.",
            f"- peak mem ({', '.join(sorted(mem_kind))}): high-water mark of load + warm-up "
            "above the level before load (rss_hwm: process RSS, weights included; see "
            "edge.profile.memory); ONNX Runtime sessions as edge-run makes them "
            "(edge.runtime.DEFAULT_MEMORY, weights of >= 64 MiB memory-mapped from the "
            "export's .onnx.data).",
            f"- source of the paper's numbers: {report.reference.source}."]


def format_markdown(report: ProfileReport) -> str:
    """The Markdown report (first line: noise verdict), section by section."""
    lines = [*_intro(report), *_latency_table(report), *_eta_table(report),
             *_part_tables(report), *_order_table(report), *_definitions(report)]
    return "\n".join(lines) + "\n"


def _csv_rows(report: ProfileReport) -> list[dict[str, Any]]:
    rows = []
    for s in report.setups:
        for b, r in s.backends.items():
            st, tot = r.stats, s.costs.total
            rows.append({
                "setup": s.setup, "backend": b, "backbone": s.backbone,
                "fusion": s.description, "height": report.options.height,
                "width": report.options.width, "providers": ";".join(r.providers),
                "params": s.params, "macs": tot.macs, "bytes_moved": tot.bytes_moved,
                "peak_activation_bytes": s.costs.peak_activation_bytes,
                "memory_kind": r.memory.kind, "peak_memory_bytes": r.memory.peak_bytes,
                "n": st.n, "min_ms": st.min_ms, "median_ms": st.median_ms,
                "mean_ms": st.mean_ms, "p90_ms": st.p90_ms, "p99_ms": st.p99_ms,
                "std_ms": st.std_ms, "fps": st.fps, "jitter": st.jitter,
                "repeat_spread": r.spread, "ratio_to_a": r.ratio_median,
                "ratio_to_a_min": r.ratio_min, "ratio_to_a_max": r.ratio_max,
                "ratio_spread": r.ratio_spread,
                "reference_runtime_ms": s.reference.runtime_ms if s.reference else None,
                "reference_ratio_to_a": s.reference_ratio, "miou": s.miou,
                "miou_source": s.miou_source, "eta": r.eta, "eta_note": r.eta_note,
                "reference_eta": s.reference.eta if s.reference else None})
    return rows


def _to_csv(fields: tuple[str, ...], rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(fields), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in fields})
    return buf.getvalue()


def format_csv(report: ProfileReport) -> str:
    """``profile.csv``: one row per setup and backend (columns :data:`CSV_FIELDS`)."""
    return _to_csv(CSV_FIELDS, _csv_rows(report))


_PART_FIELDS = ("setup", "part", "unit", "torch_ms", "macs", "bytes_read", "bytes_written",
                "bytes_moved")


def format_parts_csv(report: ProfileReport) -> str:
    """``profile_parts.csv``: per setup, part and unit, torch ms (when timed), MACs, bytes."""
    rows = []
    for s in report.setups:
        torch_ms = s.backends["torch"].part_ms if "torch" in s.backends else None
        entries = [(p, "", c) for p, c in s.costs.parts.items()]
        entries += [(k.split("/", 1)[0], k.split("/", 1)[1], c) for k, c in s.costs.units.items()]
        for part, unit, c in entries:
            key = f"{part}/{unit}" if unit else part
            rows.append({"setup": s.setup, "part": part, "unit": unit,
                         "torch_ms": torch_ms.get(key) if torch_ms else None,
                         "macs": c.macs, "bytes_read": c.bytes_read,
                         "bytes_written": c.bytes_written, "bytes_moved": c.bytes_moved})
    return _to_csv(_PART_FIELDS, rows)


def write_report(report: ProfileReport, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write the five report files into ``out_dir`` (atomically); returns name -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "markdown": write_text_atomic(out / "profile.md", format_markdown(report)),
        "csv": write_text_atomic(out / "profile.csv", format_csv(report)),
        "parts_csv": write_text_atomic(out / "profile_parts.csv", format_parts_csv(report)),
        "json": write_json_atomic(out / "profile.json", report_json(report)),
        "plot": plot_eta(report, out / "eta.png"),
    }
    return paths


def report_json(report: ProfileReport) -> dict[str, Any]:
    """The report as a JSON-ready dict (what ``profile.json`` holds)."""
    return _jsonable(report.to_dict())


def _jsonable(obj: Any) -> Any:
    """Replace non-finite floats (JSON has none) by None, recursively."""
    if isinstance(obj, float):
        return obj if obj == obj and obj not in (float("inf"), float("-inf")) else None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return obj

