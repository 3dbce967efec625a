"""``edge-label``: the geometry pipeline over a source, written as a labelled dataset.

:func:`label_source` opens a dataset folder, a recording (``edge-run
--record``) or a side-by-side stereo video (:func:`edge.pipeline.sources.make_source`),
runs the geometry stage and the geometry mode on every frame and writes the
recorded-dataset layout (:mod:`edge.data.recording`): ``rgb/``,
``depth_u16/`` (and ``right/`` for stereo), ``label/`` with 255 = ignore
where the geometry is unsure (:mod:`edge.geometry.labels`),
``confidence/``, ``weak/`` (the geometry's class where the labels
abstain, for ``edge-train --set weak_weight=``: :func:`edge.geometry.labels.weak_labels`),
``camera.json``, ``label.yaml`` (the resolved settings)
and ``summary.json`` (fractions labelled, ignored, per class).

Frames and labels are written at the size of the image as read: a reader's
side crop (GMRP) is filled with 255 in the labels (and weak labels), 0 in the images and the
depth (:func:`edge.postprocess.full_frame`), and ``camera.json`` names the
crop, so the folder reads back as the source did. The
drivable-area / anomaly persistence over frames is not applied (each frame
is labelled on its own; a recording's frames are ``--record-every`` apart).

Tested by ``tests/pipeline/test_labeler.py`` and ``tests/cli/test_label.py``.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from edge.errors import InputError
from edge.geometry.labels import IGNORE, LabelConfig, geometry_labels, weak_labels
from edge.geometry.segment import noise_sensor, segment_geometry
from edge.pipeline.pipeline_config import PipelineConfig
from edge.pipeline.sources.factory import SourceSpec, make_source

__all__ = ["label_source"]

log = logging.getLogger("edge.pipeline")


def _uncropped(frame: Any) -> tuple[Any, tuple[int, int, int, int] | None]:
    """The frame's intrinsics before its reader's crop, and the crop."""
    crop = frame.crop
    if crop is None:
        return frame.intrinsics, None
    intr = frame.intrinsics
    from edge._kernels import kernels

    full = kernels.Intrinsics(intr.fx, intr.fy, intr.cx + crop.x0, intr.cy + crop.y0,
                              intr.baseline)
    return full, (crop.y0, crop.y1, crop.x0, crop.x1)


def _write_frame(out: Path, frame: Any, disparity: np.ndarray, sensor: str,
                 label: np.ndarray, confidence: np.ndarray, weak: np.ndarray) -> np.ndarray:
    """Write the frame's files at the size of the image as read; returns the label written."""
    from edge.data.recording import write_sample
    from edge.postprocess import MASK_FILL, full_frame

    crop = frame.crop
    depth = frame.depth
    if depth is None:                      # stereo: the matched disparity as depth
        fb = np.float32(frame.intrinsics.focal_baseline)
        depth = np.where(disparity > 0, fb / np.maximum(disparity, 1e-6), 0).astype(np.float32)
    right = frame.right if sensor == "stereo" else None
    full = full_frame(label, crop, MASK_FILL["labels"])
    write_sample(out, frame.name, full_frame(frame.rgb, crop, 0),
                 depth=full_frame(depth, crop, 0),
                 right=full_frame(right, crop, 0) if right is not None else None,
                 label=full, confidence=full_frame(confidence, crop, 0),
                 weak=full_frame(weak, crop, MASK_FILL["labels"]))
    return full


def label_source(spec: SourceSpec, out_dir: str | os.PathLike[str], *,
                 rig: str | os.PathLike[str] | None = None,
                 config: PipelineConfig | None = None, labels: LabelConfig | None = None,
                 frames: int | None = None, progress: bool = False) -> dict[str, Any]:
    """Label every frame of a source from geometry and write the dataset.

    Args:
        spec: the source (``kind="path"``: a dataset folder, recording or video).
        out_dir: the output folder (created; files in it are replaced).
        rig: rig file (videos: rectification and intrinsics).
        config: the pipeline settings (``--set geometry.* / dt.* / stereo.*``).
        labels: :class:`edge.geometry.labels.LabelConfig`.
        frames: label at most this many frames.
        progress: a tqdm bar on stderr.

    Returns:
        The summary written to ``summary.json``: frames, pixel fractions
        (``labelled``, ``ignored``, ``weak``: the ignored ones that have a weak
        label; per class of the labelled ones), degraded
        frames, the crop.

    Raises:
        InputError / ConfigError: bad source, rig or settings (exit 2).
        OSError: an output cannot be written.
    """
    from edge.data.recording import write_camera
    from edge.io import write_json_atomic, write_text_atomic
    from edge.pipeline.core import Pipeline
    from edge.rig import load_rig

    cfg = config or PipelineConfig()
    lcfg = labels or LabelConfig()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rig_obj = load_rig(rig) if rig is not None else None
    source = make_source(spec, rig=rig_obj, frames=frames)
    source.open()
    try:
        pipe = Pipeline(None, rig_obj, config=cfg)
        counts, summary, camera = _label_frames(source, pipe, cfg, lcfg, out, progress)
    finally:
        source.close()
    if camera is None:
        raise InputError(f"{source.description} gave no frames to label")
    write_camera(out, *camera)
    total = int(counts.sum())
    kept = total - int(counts[IGNORE])
    summary.update({
        "labelled": kept / total if total else 0.0,
        "ignored": int(counts[IGNORE]) / total if total else 0.0,
        "weak": summary["weak"] / total if total else 0.0,
        "classes": {name: (int(counts[k]) / kept if kept else 0.0)
                    for k, name in ((0, "background"), (1, "drivable"), (2, "anomaly"))},
        "ignore_value": IGNORE, "out": str(out),
    })
    import yaml

    write_text_atomic(out / "label.yaml", "# edge-label: the resolved settings\n" + yaml.safe_dump(
        {"source": spec.describe(), "rig": str(rig) if rig else None,
         "geometry": dataclasses.asdict(cfg.geometry), "dt": dict(cfg.dt),
         "disparity": cfg.disparity, "labels": dataclasses.asdict(lcfg)}, sort_keys=False))
    write_json_atomic(out / "summary.json", summary)
    return summary


def _label_frames(source: Any, pipe: Any, cfg: PipelineConfig, lcfg: LabelConfig, out: Path,
                  progress: bool) -> tuple[np.ndarray, dict[str, Any], tuple | None]:
    """Label and write every frame: (label value counts, summary, camera.json arguments)."""
    counts = np.zeros(256, np.int64)
    summary: dict[str, Any] = {"source": source.description, "frames": 0, "degraded": 0,
                               "crop": None, "weak": 0}
    recorded = getattr(source, "sensor", None)        # a recording's camera.json
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=source.length, desc="edge-label", unit="frame", file=sys.stderr)
    camera = None
    for frame in source:
        prepared = pipe.geometry_stage(frame)
        sensor = recorded or noise_sensor(frame, cfg.disparity)
        result = segment_geometry(frame.rgb, prepared.disparity, prepared.dt, cfg.geometry,
                                  intrinsics=frame.intrinsics, sensor=sensor)
        label, confidence = geometry_labels(result, cfg.geometry, lcfg)
        weak = weak_labels(result, label, cfg.geometry.colour_band)
        written = _write_frame(out, frame, prepared.disparity, sensor, label, confidence, weak)
        counts += np.bincount(written.ravel(), minlength=256)
        summary["weak"] += int((weak != IGNORE).sum())
        summary["frames"] += 1
        summary["degraded"] += int(not prepared.dt.ok)
        if camera is None:
            intr, crop = _uncropped(frame)
            camera = (intr, sensor, crop)
            summary["crop"] = frame.crop.to_dict() if frame.crop is not None else None
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return counts, summary, camera
