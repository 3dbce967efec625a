"""``evaluate``: a model on a labelled set -> the benchmark metrics and their artefacts.

No torch unless the model is a checkpoint: an ``.onnx`` model runs through
ONNX Runtime (any :class:`~edge.runtime.Runner` can be passed in), the data
through the readers and :func:`edge.preprocess.frame_inputs`, the metrics
through :mod:`edge.metrics` (numpy). A checkpoint and its export therefore
differ only in the logits, and give equal metrics up to the export's
numerical error. Tested by ``tests/cli/test_eval.py``.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from edge.data.frame import Frame
from edge.errors import InputError
from edge.evaluation.eval_config import EvalConfig, provider_options
from edge.evaluation.report import plot_pr_curves, write_overlay
from edge.evaluation.runners import describe_runner, fixed_batch, load_runner
from edge.io import write_json_atomic, write_text_atomic
from edge.metadata import RGB, SECOND, ModelMetadata, decision_outline, logits_of, model_feed
from edge.metrics import KittiRoadMetrics, SegmentationMetrics, format_metrics_table
from edge.metrics.segmentation import benchmark_class_indices
from edge.overrides import config_to_dict
from edge.postprocess import class_map, colour_outline, softmax, to_source_resolution
from edge.preprocess import InputBundle, frame_inputs, resize_image
from edge.runtime.protocol import Runner

__all__ = ["EvalResult", "evaluate", "format_kitti_table", "select_frames"]


@dataclasses.dataclass
class EvalResult:
    """What :func:`evaluate` measured and wrote.

    Attributes:
        metrics: the metrics dict (BRIEF §9 keys in percent, plus ``frames``,
            ``model``, ``layout``, ``resolution``, ``confusion`` and, on KITTI,
            ``kitti``).
        table: the printable metrics table (Markdown).
        files: artefact name -> path (``metrics``, ``pr_curve``, ``config``,
            ``overlays`` ...); empty without an output folder.
    """

    metrics: dict[str, Any]
    table: str
    files: dict[str, Path]


def select_frames(frames: Sequence[Frame], cfg: EvalConfig) -> list[int]:
    """Indices of the frames to evaluate (``frame_list``, then ``limit``)."""
    indices = list(range(len(frames)))
    if cfg.frame_list:
        from edge.data.splits import read_name_list

        names = getattr(frames, "names", None) or [frames[i].name for i in indices]
        where = {n: i for i, n in enumerate(names)}
        wanted = read_name_list(cfg.frame_list)
        missing = [n for n in wanted if n not in where]
        if missing:
            raise InputError(f"{len(missing)} frame(s) of {cfg.frame_list} are not in the "
                             f"dataset (first: {missing[0]}); check the list")
        indices = [where[n] for n in wanted]
    if cfg.limit:
        indices = indices[: cfg.limit]
    return indices


def _pct(v: float) -> float | None:
    return None if not np.isfinite(v) else round(100.0 * float(v), 4)


def format_kitti_table(kitti: dict[str, dict[str, Any]]) -> str:
    """Markdown table of the ``kitti`` block of a metrics dict (percent)."""
    lines = ["| KITTI road | MaxF | AP (11-pt) | precision | recall |", "|---|---|---|---|---|"]
    for view, s in kitti.items():
        cells = ["-" if s[k] is None else f"{s[k]:.2f}"
                 for k in ("maxf", "ap", "precision", "recall")]
        lines.append(f"| {view} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _check_model(runner: Runner, cfg: EvalConfig) -> ModelMetadata:
    """The runner's metadata; InputError without it or for a modality the model lacks."""
    meta = runner.metadata
    if meta is None:
        raise InputError(f"{runner.name} has no dfm-edge metadata (setup, modality, "
                         f"normalisation); export it with edge-export")
    if cfg.second_modality and cfg.second_modality != meta.second_modality:
        raise InputError(f"--set second_modality={cfg.second_modality}: the model "
                         f"{runner.name} takes {meta.second_modality!r} "
                         f"({meta.second_channels} channel(s)); omit the key or pass a model "
                         f"trained on {cfg.second_modality!r}")
    return meta


def _labelled(frame: Frame) -> Frame:
    """The frame itself; an unlabelled frame is an InputError."""
    if frame.label is None:
        raise InputError(f"frame {frame.name!r} has no label; evaluation needs "
                         f"ground truth (label/ or gt_image_2/)")
    return frame


@dataclasses.dataclass
class _Tally:
    """The metrics accumulated frame by frame, and the overlays drawn.

    ``resolution`` is ``network`` (metrics on the network's output grid) or
    ``source`` (probabilities resized to the frame first); the KITTI road
    protocol and the overlays always use the source resolution. Overlays are
    kept in memory (at most ``overlays`` frames) and written with the other
    artefacts once every frame went through, so a failed run leaves no
    ``overlays/`` folder.
    """

    seg: SegmentationMetrics
    outline: tuple[int, int] | None  # (anomaly index, input width) of the colour outline
    kitti: KittiRoadMetrics | None
    road_index: int | None
    resolution: str
    overlay_dir: Path | None
    overlays: int
    overlay_paths: list[str] = dataclasses.field(default_factory=list)
    pending: list[tuple[Path, np.ndarray, np.ndarray, Any]] = dataclasses.field(
        default_factory=list)

    def add(self, frames: Any, frame: Frame, bundle: InputBundle, probs: np.ndarray) -> None:
        """One frame's probabilities (K, h, w) float32 on the network grid."""
        overlay = self.overlay_dir is not None and len(self.pending) < self.overlays
        full = to_source_resolution(probs, *frame.shape) \
            if self.resolution == "source" or self.kitti is not None or overlay else None
        grid, label = (probs, bundle.label) if self.resolution == "network" else \
            (full, frame.label)
        # the outline's class ids (None: the metrics decide from the probabilities)
        cut = self._decide(grid, frame.rgb) if self.outline is not None else None
        self.seg.update(grid, label, cut)
        if self.kitti is not None and self.road_index is not None:
            calib = frames.calib(frame.name) if self.kitti.bev else None
            self.kitti.update(full[self.road_index], frame.label, calib)
        if overlay:
            shown = cut if cut is not None and grid is full else self._decide(full, frame.rgb)
            self.pending.append((self.overlay_dir / f"{frame.name}.png", frame.rgb, shown,
                                 frame.label))

    def _decide(self, probs: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        """(H, W) class ids of (K, H, W) probabilities: the operating point, then the
        colour outline when on (``rgb`` resized to the probabilities' grid)."""
        classes = class_map(probs, self.seg.operating_point)
        if self.outline is None:
            return classes
        h, w = probs.shape[1:]
        if rgb.shape[:2] != (h, w):
            rgb = resize_image(rgb, h, w)
        return colour_outline(classes, probs, rgb, *self.outline)

    def write_overlays(self) -> None:
        """Write the overlays kept by :meth:`add` (after the last frame)."""
        for path, rgb, predicted, label in self.pending:
            self.overlay_paths.append(str(write_overlay(path, rgb, predicted, label)))
        self.pending = []


def _probabilities(runner: Runner, bundles: Sequence[InputBundle], batch: int) -> np.ndarray:
    """Softmax of one inference over the bundles (N, K, h, w) float32; the batch is padded
    to ``batch`` with the last frame for a model with a fixed batch."""
    rgb = np.concatenate([b.feed[RGB] for b in bundles])
    second = np.concatenate([b.feed[SECOND] for b in bundles])
    pad = batch - len(bundles)
    if pad > 0:
        rgb = np.concatenate([rgb, np.repeat(rgb[-1:], pad, axis=0)])
        second = np.concatenate([second, np.repeat(second[-1:], pad, axis=0)])
    logits = logits_of(runner.infer(model_feed(rgb, second)), runner.name)
    return softmax(np.asarray(logits, np.float32), axis=1)[: len(bundles)]


def _run_frames(runner: Runner, frames: Any, indices: Sequence[int], cfg: EvalConfig,
                options: Any, tally: _Tally, progress: bool) -> None:
    """Feed the chosen frames through the runner in batches into the tally."""
    fixed = fixed_batch(runner)
    batch = fixed or cfg.batch
    bar = None
    try:
        for start in range(0, len(indices), batch):
            chunk = [_labelled(frames[i]) for i in indices[start:start + batch]]
            if progress and bar is None:                # after the first frames read fine
                from tqdm import tqdm

                bar = tqdm(total=len(indices), desc="edge-eval", unit="frame", file=sys.stderr)
            bundles = [frame_inputs(frame, runner.metadata, roll=cfg.roll, options=options)
                       for frame in chunk]
            probs = _probabilities(runner, bundles, batch if fixed else len(chunk))
            for frame, bundle, p in zip(chunk, bundles, probs):
                tally.add(frames, frame, bundle, p)
            if bar is not None:
                bar.update(len(chunk))
    finally:
        if bar is not None:
            bar.close()


def _open_frames(data: str | os.PathLike[str] | Sequence[Frame], layout: str,
                 dataset_name: str | None) -> tuple[Any, str, str]:
    """(frames, their layout, the dataset's name)."""
    from edge.data.readers import open_dataset

    folder = isinstance(data, (str, os.PathLike))
    frames = open_dataset(data, layout) if folder else data
    name = dataset_name or (Path(data).name if folder
                            else str(getattr(frames, "root", "frames")))
    return frames, getattr(frames, "layout", layout), name


def _write_artefacts(out: Path, metrics: dict[str, Any], curves: Any, title: str,
                     tally: _Tally, resolved: dict[str, Any]) -> dict[str, Path]:
    files = {"metrics": write_json_atomic(out / "metrics.json", metrics)}
    tally.write_overlays()
    pr = plot_pr_curves(curves, out / "pr_curve.png", title=title,
                        ap={k: v["ap"] for k, v in metrics["classes"].items()})
    if pr is not None:
        files["pr_curve"] = pr
    if tally.overlay_paths:
        files["overlays"] = out / "overlays"
    files["config"] = write_text_atomic(out / "config.yaml",
                                        yaml.safe_dump(resolved, sort_keys=False))
    return files


def evaluate(model: str | os.PathLike[str] | Runner,
             data: str | os.PathLike[str] | Sequence[Frame], *, layout: str = "auto",
             out_dir: str | os.PathLike[str] | None = None,
             config: EvalConfig | None = None, progress: bool = False,
             dataset_name: str | None = None) -> EvalResult:
    """Evaluate a model on a labelled dataset.

    Args:
        model: ``.onnx`` path, checkpoint path (:func:`load_runner`; closed
            afterwards), or a :class:`~edge.runtime.Runner` (left open).
        data: a dataset folder (GMRP, synthetic or KITTI road layout) or an
            already opened reader (``edge.data.readers.open_dataset``).
        layout: ``auto``, ``gmrp``, ``synthetic`` or ``kitti`` (folders only).
        out_dir: where ``metrics.json``, ``pr_curve.png``, ``overlays/`` and
            ``config.yaml`` go (None = write nothing).
        config: evaluation options.
        progress: tqdm bar on stderr.
        dataset_name: the ``dataset`` value of the metrics file (default the
            folder name).

    Raises:
        InputError: unreadable model or data, unlabelled frames, modality guard.
        BackendError: ONNX Runtime cannot run the model (native library).
    """
    from edge._kernels import kernels

    cfg = config or EvalConfig()
    owned = isinstance(model, (str, os.PathLike))
    runner = load_runner(model, device=cfg.device, providers=cfg.providers or None,
                         threads=cfg.threads, provider_options=provider_options(cfg)
                         ) if owned else model
    out = Path(out_dir) if out_dir is not None else None
    try:
        meta = _check_model(runner, cfg)
        frames, chosen_layout, name = _open_frames(data, layout, dataset_name)
        indices = select_frames(frames, cfg)
        if not indices:
            raise InputError("no frames to evaluate; check --set limit / frame_list")
        resolution = cfg.resolution if cfg.resolution != "auto" else (
            "source" if chosen_layout == "kitti" else "network")
        options = kernels.DTOptions(delta=cfg.delta)
        point, cut = decision_outline(meta, cfg.decision, cfg.outline)
        tally = _Tally(SegmentationMetrics(meta.class_names, bins=cfg.bins,
                                           operating_point=point),
                       (meta.anomaly_index, meta.input_width) if cut else None,
                       KittiRoadMetrics(bev=cfg.kitti_bev) if chosen_layout == "kitti" else None,
                       benchmark_class_indices(meta.class_names).get("drivable"), resolution,
                       out / "overlays" if out is not None else None, cfg.overlays)
        _run_frames(runner, frames, indices, cfg, options, tally, progress)
        described = describe_runner(runner)
    finally:
        if owned:
            runner.close()
    result = tally.seg.result()
    extra: dict[str, Any] = {"frames": len(indices), "layout": chosen_layout,
                             "model": described, "second_modality": meta.second_modality,
                             "input_size": [meta.input_height, meta.input_width],
                             "resolution": resolution, "delta": cfg.delta,
                             "outline": "colour" if cut else "none"}
    if tally.kitti is not None:
        extra["kitti"] = {view: {k: _pct(v) for k, v in s.items()}
                          for view, s in tally.kitti.result().items()}
    metrics = result.to_json(setup=meta.setup, dataset=name, **extra)
    decided = ("argmax" if point is None else
               f"{meta.class_names[point[0]]} where p >= {point[1]:g}") + \
        (", outlines cut by colour" if cut else "")
    title = (f"{meta.setup} ({described['kind']}, {meta.second_modality}) on "
             f"{name}: {len(indices)} frames, {resolution} resolution, {decided}")
    table = format_metrics_table(metrics, title=title)
    if tally.kitti is not None:
        table += "\n\n" + format_kitti_table(metrics["kitti"])
    files: dict[str, Path] = {}
    if out is not None:
        resolved = {"eval": config_to_dict(cfg),
                    "model": {**described, "metadata": meta.to_dict()},
                    "data": {"path": str(data) if isinstance(data, (str, os.PathLike))
                             else name, "layout": chosen_layout, "frames": len(indices)},
                    "dt_options": dataclasses.asdict(options)}
        files = _write_artefacts(out, metrics, result.curves, title, tally, resolved)
    return EvalResult(metrics, table, files)
