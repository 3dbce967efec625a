"""The benchmark's segmentation metrics over a set (BRIEF §6 and §9; numpy, and
OpenCV's :mod:`edge.postprocess` only for a model's operating point).

:class:`SegmentationMetrics` accumulates, frame by frame, a confusion
matrix of the argmax prediction (or of a model's operating point, an anomaly
probability threshold) and, for each benchmark class (drivable
area, road anomaly), a :class:`~edge.metrics.curves.ScoreHistogram` of its
softmax probability. :meth:`SegmentationMetrics.result` turns them into per
class precision, recall, F-score, IoU and AP, and the means mFsc, mIoU and
mAP over the benchmark classes only (background excluded, as in the
paper's tables). A benchmark class without ground-truth pixels in the set
(the model has no such output, or the set has none of it, e.g. road
anomalies on KITTI road) has NaN scores and is left out of the means.

The metrics file (BRIEF §9) is :meth:`SegmentationResult.to_json`: values
in percent, ``null`` for undefined scores.

Tested by ``tests/metrics/test_confusion.py`` and ``tests/metrics/test_curves.py``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from edge.metrics.confusion import IGNORE_INDEX, ConfusionMatrix
from edge.metrics.curves import PRCurve, ScoreHistogram, max_iou

__all__ = [
    "BENCHMARK_CLASSES",
    "SegmentationMetrics",
    "SegmentationResult",
    "benchmark_class_indices",
    "format_metrics_table",
]

#: The classes the benchmark's means are taken over, in table order.
BENCHMARK_CLASSES: tuple[str, ...] = ("drivable", "anomaly")
_SCORE_KEYS = ("precision", "recall", "fscore", "iou", "ap")


def benchmark_class_indices(class_names: Sequence[str]) -> dict[str, int]:
    """Map the benchmark classes to output channels of a model.

    A class is found by name (``drivable``, ``anomaly``); failing that,
    GMRP's ids are used (1 drivable area, 2 road anomaly) when the model has
    that many outputs. A 2-class road model (KITTI) thus gets drivable only.

    Returns:
        ``{"drivable": index, "anomaly": index}`` with the classes that exist.
    """
    names = [str(n).lower() for n in class_names]
    out: dict[str, int] = {}
    for gmrp_id, name in enumerate(BENCHMARK_CLASSES, start=1):
        if name in names:
            out[name] = names.index(name)
        elif gmrp_id < len(names) and gmrp_id not in out.values():
            out[name] = gmrp_id
    return out


def _pct(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else round(100.0 * value, 4)


def _nanmean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


@dataclasses.dataclass
class SegmentationResult:
    """Metrics of a set (fractions in [0, 1]; NaN where undefined).

    Attributes:
        classes: benchmark class name -> {precision, recall, fscore, iou, ap}.
        mfscore, miou, map: means over the benchmark classes with defined scores.
        confusion: (K, K) int64 confusion matrix (rows = truth).
        class_names: the model's class names (rows / columns of ``confusion``).
        curves: benchmark class name -> its precision-recall curve.
        pixels: counted (non-void) pixels.
        best_threshold: benchmark class name -> ``(IoU, threshold)`` of
            :func:`edge.metrics.curves.max_iou`: the operating point where that
            class alone decides at ``>=`` threshold (``edge-train --set
            operating_point=true`` takes the anomaly class's from validation).
        operating_point: the ``(class index, threshold)`` the confusion matrix was
            counted at (None: argmax).
    """

    classes: dict[str, dict[str, float]]
    mfscore: float
    miou: float
    map: float
    confusion: np.ndarray
    class_names: tuple[str, ...]
    curves: dict[str, PRCurve]
    pixels: int
    best_threshold: dict[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    operating_point: tuple[int, float] | None = None

    def to_json(self, *, setup: str, dataset: str, **extra: Any) -> dict[str, Any]:
        """The BRIEF §9 metrics file: ``{"setup", "dataset", "classes", "mfscore", "miou",
        "map"}`` in percent, then ``extra`` keys, ``decision`` (``"argmax"`` or ``{"class",
        "threshold"}``: how the confusion was counted), ``best_threshold`` (class ->
        ``{"iou"`` percent, ``"threshold"}``), the pixel count and the confusion matrix."""
        out: dict[str, Any] = {
            "setup": setup,
            "dataset": dataset,
            "classes": {name: {k: _pct(v) for k, v in scores.items()}
                        for name, scores in self.classes.items()},
            "mfscore": _pct(self.mfscore),
            "miou": _pct(self.miou),
            "map": _pct(self.map),
        }
        out.update(extra)
        op = self.operating_point
        out["decision"] = "argmax" if op is None else {
            "class": self.class_names[op[0]], "threshold": op[1]}
        out["best_threshold"] = {
            name: {"iou": _pct(iou), "threshold": None if math.isnan(t) else t}
            for name, (iou, t) in self.best_threshold.items()}
        out["pixels"] = self.pixels
        out["confusion"] = {"class_names": list(self.class_names),
                            "matrix": self.confusion.tolist()}
        return out


class SegmentationMetrics:
    """Accumulate the benchmark metrics over a set of frames.

    Args:
        class_names: the model's classes (one per logits channel).
        bins: probability levels of the AP histograms (1000: thresholds k/1000).
        ignore_index: void label value (not counted).
        operating_point: ``(class index, threshold)``: count the confusion matrix
            at a model's operating point (:func:`edge.postprocess.class_map`);
            None: argmax. The curves and AP do not depend on it.
    """

    def __init__(self, class_names: Sequence[str], *, bins: int = 1000,
                 ignore_index: int = IGNORE_INDEX,
                 operating_point: tuple[int, float] | None = None) -> None:
        self.operating_point = operating_point
        self.class_names = tuple(str(n) for n in class_names)
        self.ignore_index = int(ignore_index)
        self.confusion = ConfusionMatrix(len(self.class_names), ignore_index)
        self.indices = benchmark_class_indices(self.class_names)
        self.histograms = {name: ScoreHistogram(bins) for name in self.indices}

    def update(self, probs: np.ndarray, label: np.ndarray,
               classes: np.ndarray | None = None) -> None:
        """Add one frame or a batch.

        Args:
            probs: (K, H, W) or (N, K, H, W) float class probabilities (softmax
                of the logits; any map with the same argmax gives the same
                confusion matrix, but AP needs probabilities in [0, 1]).
            label: (H, W) or (N, H, W) integer labels; ``ignore_index`` is void.
            classes: the predicted class ids, shaped as ``label``, where the
                decision is more than the operating point (the colour outline,
                :func:`edge.postprocess.colour_outline`); None: from ``probs``.

        Raises:
            ValueError: shapes do not match or labels are out of range.
        """
        p = np.asarray(probs)
        lab = np.asarray(label)
        if p.ndim == 3:
            p, lab = p[None], lab[None]
        if p.ndim != 4 or lab.shape != (p.shape[0],) + p.shape[2:]:
            raise ValueError(f"probs {np.shape(probs)} must be (K, H, W) or (N, K, H, W) with "
                             f"labels (H, W) or (N, H, W), got labels {np.shape(label)}")
        if p.shape[1] != len(self.class_names):
            raise ValueError(f"probs have {p.shape[1]} classes; the metrics were set up for "
                             f"{len(self.class_names)} ({', '.join(self.class_names)})")
        if classes is not None:
            predicted = np.asarray(classes).reshape(lab.shape)
        elif self.operating_point is None:
            predicted = p.argmax(axis=1)
        else:
            from edge.postprocess import class_map  # OpenCV, only for this decision

            predicted = np.stack([class_map(frame, self.operating_point) for frame in p])
        self.confusion.update(lab, predicted)
        valid = lab != self.ignore_index
        for name, idx in self.indices.items():
            self.histograms[name].update(p[:, idx], lab == idx, valid)

    def state_arrays(self) -> list[np.ndarray]:
        """The int64 count arrays, in a fixed order (sum them across processes in place)."""
        arrays = [self.confusion.matrix]
        for name in self.indices:
            arrays += [self.histograms[name].positives, self.histograms[name].negatives]
        return arrays

    def merge(self, other: SegmentationMetrics) -> None:
        """Add another accumulator's counts (same classes and bins)."""
        if other.class_names != self.class_names:
            raise ValueError("cannot merge metrics of different class lists")
        for mine, theirs in zip(self.state_arrays(), other.state_arrays()):
            mine += theirs

    def result(self) -> SegmentationResult:
        """Scores of everything accumulated so far."""
        classes: dict[str, dict[str, float]] = {}
        curves: dict[str, PRCurve] = {}
        for name in BENCHMARK_CLASSES:
            if name not in self.indices or not self.confusion.matrix[self.indices[name]].any():
                # no such output, or no ground truth of it in the set (e.g. anomalies on
                # KITTI road): not part of this benchmark, so no scores and not in the means
                classes[name] = dict.fromkeys(_SCORE_KEYS, math.nan)
                continue
            s = self.confusion.scores(self.indices[name])
            hist = self.histograms[name]
            classes[name] = {"precision": s.precision, "recall": s.recall,
                             "fscore": s.fscore, "iou": s.iou,
                             "ap": hist.average_precision()}
            curves[name] = hist.curve()
        return SegmentationResult(
            classes=classes,
            mfscore=_nanmean([c["fscore"] for c in classes.values()]),
            miou=_nanmean([c["iou"] for c in classes.values()]),
            map=_nanmean([c["ap"] for c in classes.values()]),
            confusion=self.confusion.matrix.copy(),
            class_names=self.class_names,
            curves=curves,
            pixels=self.confusion.total,
            best_threshold={name: max_iou(curve) for name, curve in curves.items()},
            operating_point=self.operating_point,
        )


def format_metrics_table(metrics: Mapping[str, Any], title: str = "") -> str:
    """A Markdown table of a metrics dict (:meth:`SegmentationResult.to_json`, percent)."""
    def cell(v: Any) -> str:
        return "-" if v is None else f"{v:.2f}"

    lines = [title] if title else []
    lines += ["| class | precision | recall | F-score | IoU | AP |",
              "|---|---|---|---|---|---|"]
    for name, scores in metrics["classes"].items():
        lines.append(f"| {name} | " + " | ".join(cell(scores[k]) for k in _SCORE_KEYS) + " |")
    lines.append(f"| **mean** | | | {cell(metrics['mfscore'])} | {cell(metrics['miou'])} | "
                 f"{cell(metrics['map'])} |")
    return "\n".join(lines)
