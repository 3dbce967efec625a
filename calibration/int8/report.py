"""FP32 / FP16 / INT8 side by side: mIoU on the evaluation frames and ONNX Runtime latency.

- **Accuracy**: :func:`edge.evaluation.run.evaluate` (the project's one
  metric implementation, BRIEF §9 metrics in percent) on the same frames
  for every model; the evaluation frames are disjoint from the
  calibration frames (see :mod:`calibration.int8`).
- **FP16**: exported from the checkpoint with ``export_onnx(fp16=True)``
  in the INT8 model's form (no second converter); skipped, with the reason
  in the report, when no checkpoint is known or torch is missing.
- **Latency**: one :class:`edge.runtime.OrtRunner` per model, all with the
  same thread count, fed the same frame; two warm-up runs each, then
  ``latency_iters`` rounds in which every model runs once (round-robin, so
  a load change on the machine hits all of them alike). Median, p90 and
  mean of the runners' own timings, in milliseconds.

Tested by ``tests/calibration/test_int8.py``.
"""

from __future__ import annotations

import os
import platform
import shutil
import statistics
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from calibration.report_paths import report_path
from edge.errors import EdgeError
from edge.io import write_json_atomic, write_text_atomic
from edge.profile.environment import cpu_isa

__all__ = ["compare_precisions", "find_checkpoint", "format_markdown", "round_robin_latency",
           "write_report"]

_WARMUP = 2
#: Pause before each timed run of a round-robin (s). ORT's intra-op workers spin for a
#: while after a run; the next model's run would share the cores with the previous
#: session's spinning threads. Measured (AMD EPYC, 2 threads, E RTFNet-50): INT8 run
#: right after an FP32 run 212 ms median, alone 195 ms, after a 50 ms pause 196 ms.
_PAUSE_S = 0.05


def find_checkpoint(model: Path, checkpoint: str | os.PathLike[str] | None) -> Path | None:
    """The checkpoint given, or the one the model's export report (``MODEL.json``) names.

    A path in the report that no longer exists (the folder was moved since
    the export) is looked up by its trailing components under the model's
    folder (``run/best.pt``, then ``best.pt``).
    """
    import json

    if checkpoint:
        return Path(checkpoint)
    report = model.with_suffix(".json")
    try:
        named = json.loads(report.read_text(encoding="utf-8")).get("checkpoint")
    except (OSError, ValueError, AttributeError):
        return None
    if not named:
        return None
    path = Path(named)
    candidates = [path, model.parent / path] if not path.is_absolute() else [path]
    parts = path.parts
    candidates += [model.parent.joinpath(*parts[i:]) for i in range(1, len(parts))]
    return next((c for c in candidates if c.is_file()), None)


def _fp16_model(checkpoint: Path | None, form: str, meta: Any, workdir: Path,
                threads: int | None) -> tuple[Path | None, str | None]:
    """(path, None) of an FP16 export, or (None, reason it was skipped)."""
    if checkpoint is None:
        return None, ("no checkpoint: pass --checkpoint (or export with edge-export "
                      "--checkpoint, whose report names it)")
    if not checkpoint.is_file():
        return None, f"checkpoint {checkpoint} does not exist"
    try:
        from export import export_onnx
    except ImportError as exc:
        return None, f"the FP16 export needs torch and onnx ({exc})"
    path = workdir / "fp16.onnx"
    try:
        export_onnx(None, path, form=form, checkpoint=checkpoint, fp16=True,
                    height=meta.input_height, width=meta.input_width, latency_iters=0,
                    threads=threads)
    except EdgeError as exc:
        return None, f"FP16 export failed: {exc}"
    return path, None


def round_robin_latency(paths: Mapping[str, Path], feed: dict[str, np.ndarray],
                        threads: int | None, iters: int) -> dict[str, dict[str, float]]:
    """Time ONNX models round-robin (one run of each in turn, ``iters`` rounds) on ``feed``.

    Returns per key the wall time statistics of the runners' own timings (ms:
    ``median``, ``p90``, ``mean``, ``min``, ``max``, ``runs``) and
    ``cpu_median``, the median process CPU time of a run (all threads, ms),
    which a shared machine's load inflates less than the wall time. Each timed run
    follows a pause of :data:`_PAUSE_S` (the previous session's threads stop spinning).
    """
    from edge.runtime import OrtRunner

    runners = {k: OrtRunner(p, threads=threads) for k, p in paths.items()}
    for runner in runners.values():
        for _ in range(_WARMUP):
            runner.infer(feed)
        runner.timings_ms.clear()
    cpu: dict[str, list[float]] = {k: [] for k in runners}
    for _ in range(iters):
        for key, runner in runners.items():
            time.sleep(_PAUSE_S)
            c0 = time.process_time()
            runner.infer(feed)
            cpu[key].append((time.process_time() - c0) * 1e3)
    out = {}
    for key, runner in runners.items():
        t = sorted(runner.timings_ms)
        out[key] = {"median": statistics.median(t), "p90": t[min(len(t) - 1,
                                                                 int(0.9 * len(t)))],
                    "mean": statistics.fmean(t), "min": t[0], "max": t[-1], "runs": len(t),
                    "cpu_median": statistics.median(cpu[key])}
    return out


def _size_mb(path: Path) -> float:
    size = path.stat().st_size
    data = path.with_name(path.name + ".data")
    if data.exists():
        size += data.stat().st_size
    return size / 1e6


def compare_precisions(*, fp32: Path, int8: Path, form: str, frames: Sequence[Any],
                       options: Any, checkpoint: str | os.PathLike[str] | None, meta: Any,
                       progress: bool = False) -> dict[str, Any]:
    """Evaluate and time FP32, FP16 (when possible) and INT8 on the same frames.

    Args:
        fp32: the FP32 model; int8: the INT8 model.
        form: the INT8 model's form (the FP16 export uses it too).
        frames: labelled evaluation frames (a reader or a sequence of frames).
        options: the :class:`calibration.int8.Int8Options` (threads,
            latency_iters, eval settings, fp16).
        checkpoint: for the FP16 export (see :func:`find_checkpoint`).
        meta: the FP32 model's metadata.
        progress: tqdm bars on stderr.

    Returns:
        The report dict: ``rows`` (precision, path, metrics in percent,
        latency, speed-up and mIoU delta against FP32), ``fp16_skipped``,
        ``threads``, ``frames``, ``environment``.
    """
    import onnxruntime

    from edge.evaluation.eval_config import EvalConfig
    from edge.evaluation.run import evaluate
    from edge.preprocess import frame_inputs

    workdir = Path(tempfile.mkdtemp(prefix=f".{int8.stem}.report.", dir=int8.parent))
    try:
        paths: dict[str, Path] = {"fp32": fp32}
        skipped = None
        if options.fp16:
            fp16, skipped = _fp16_model(find_checkpoint(fp32, checkpoint), form, meta, workdir,
                                        options.threads)
            if fp16 is not None:
                paths["fp16"] = fp16
        else:
            skipped = "not requested (--no-fp16)"
        paths["int8"] = int8
        config = EvalConfig(threads=options.threads or 0, overlays=0)
        metrics = {k: evaluate(p, frames, config=config, progress=progress).metrics
                   for k, p in paths.items()}
        latency = (round_robin_latency(paths, frame_inputs(frames[0], meta).feed, options.threads,
                            options.latency_iters) if options.latency_iters else {})
        sizes = {k: _size_mb(p) for k, p in paths.items()}
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    base = metrics["fp32"]
    rows = []
    for key in paths:
        m = metrics[key]
        lat = latency.get(key)
        row = {
            "precision": key,
            "model": str(paths[key]) if key != "fp16" else "(exported for the report, "
                                                           "not kept)",
            "miou": m.get("miou"),
            "mfscore": m.get("mfscore"),
            "map": m.get("map"),
            "iou": {c: v.get("iou") for c, v in m.get("classes", {}).items()},
            "delta_miou": _delta(m.get("miou"), base.get("miou")),
            "latency_ms": lat,
            "speedup": (latency["fp32"]["median"] / lat["median"]) if lat else None,
            "file_mb": round(sizes[key], 2),
        }
        rows.append(row)
    return {
        "fp32": str(fp32),
        "int8": str(int8),
        "form": form,
        "frames": int(base.get("frames", len(frames))),
        "dataset": base.get("dataset"),
        "threads": options.threads,
        "latency_iters": options.latency_iters,
        "rows": rows,
        "fp16_skipped": skipped,
        "environment": {"onnxruntime": onnxruntime.__version__,
                        "machine": platform.machine(), "cpu_flags": cpu_isa(),
                        "cpu_count": os.cpu_count()},
    }


def _delta(value: float | None, base: float | None) -> float | None:
    if value is None or base is None:
        return None
    return round(float(value) - float(base), 4)


def _fmt(value: Any, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def format_markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown page (table of the precisions)."""
    lines = [f"# INT8 report: {Path(report['int8']).name}", "",
             f"Form `{report['form']}`, {report['frames']} evaluation frames of "
             f"`{report.get('dataset')}` (disjoint from the "
             f"{report.get('calibration_frames', '?')} calibration frames), ONNX Runtime "
             f"{report['environment']['onnxruntime']} CPU, threads "
             f"{report['threads'] or 'default'}, {report['latency_iters']} round-robin runs "
             f"per model.", "",
             "| precision | mIoU % | delta mIoU | drivable IoU % | anomaly IoU % | latency ms "
             "(median) | p90 ms | speed-up | MB |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in report["rows"]:
        lat = r["latency_ms"] or {}
        lines.append(
            f"| {r['precision']} | {_fmt(r['miou'])} | {_fmt(r['delta_miou'], '+.2f')} | "
            f"{_fmt(r['iou'].get('drivable'))} | {_fmt(r['iou'].get('anomaly'))} | "
            f"{_fmt(lat.get('median'), '.1f')} | {_fmt(lat.get('p90'), '.1f')} | "
            f"{_fmt(r['speedup'], '.2f')} | {_fmt(r['file_mb'], '.1f')} |")
    if report.get("fp16_skipped"):
        lines += ["", f"FP16 skipped: {report['fp16_skipped']}."]
    if "exclusion" in report:
        lines += ["", f"Float islands: {', '.join(report['exclusion']) or 'none'} "
                      f"({report.get('float_nodes', 0)} float nodes besides Q/DQ); argmax "
                      f"agreement with FP32 on the calibration frames "
                      f"{100 * report.get('agreement_on_calibration', float('nan')):.2f} %."]
    return "\n".join(lines) + "\n"


def write_report(report: dict[str, Any], int8: Path) -> tuple[Path, Path]:
    """``<stem>.report.json`` and ``<stem>.report.md`` beside the INT8 model (atomic)."""
    json_path = write_json_atomic(report_path(int8, "report"), report)
    md_path = write_text_atomic(report_path(int8, "report", ".md"), format_markdown(report))
    return json_path, md_path
