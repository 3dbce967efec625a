"""Confusion-matrix accumulation and the per-class scores derived from it (numpy only).

Rows are ground-truth classes, columns predicted classes; pixels whose label
is ``ignore_index`` (255, void) are not counted. Per class ``c``:

- precision ``TP / (TP + FP)``, recall ``TP / (TP + FN)``,
- F-score ``2 P R / (P + R)`` (computed as ``2TP / (2TP + FP + FN)``, so a class
  that is present but never predicted scores 0), IoU ``TP / (TP + FP + FN)``,

with ``TP = M[c, c]``, ``FP = sum(M[:, c]) - TP``, ``FN = sum(M[c, :]) - TP``,
accumulated over the whole set (not averaged per image). A score whose
denominator is 0 (a class absent from both the labels and the predictions)
is NaN, so means can leave it out.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["IGNORE_INDEX", "ClassScores", "ConfusionMatrix", "class_scores"]

#: Label value of void pixels (not counted anywhere).
IGNORE_INDEX = 255


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den > 0 else math.nan


@dataclasses.dataclass(frozen=True)
class ClassScores:
    """Scores of one class from a confusion matrix (fractions in [0, 1], NaN if undefined).

    Attributes:
        tp, fp, fn: pixel counts.
        precision, recall, fscore, iou: see the module docstring.
    """

    tp: int
    fp: int
    fn: int
    precision: float
    recall: float
    fscore: float
    iou: float


def class_scores(matrix: np.ndarray, cls: int) -> ClassScores:
    """Scores of class ``cls`` from a (K, K) confusion matrix (rows = truth).

    Raises:
        ValueError: the matrix is not square or ``cls`` is out of range.
    """
    m = np.asarray(matrix)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ValueError(f"confusion matrix must be (K, K), got {m.shape}")
    if not 0 <= cls < m.shape[0]:
        raise ValueError(f"class {cls} out of range for a {m.shape[0]}-class matrix")
    tp = int(m[cls, cls])
    fp = int(m[:, cls].sum()) - tp
    fn = int(m[cls, :].sum()) - tp
    precision = _ratio(tp, tp + fp)
    recall = _ratio(tp, tp + fn)
    # 2PR/(P+R) written as 2TP/(2TP+FP+FN): the same value where P and R exist, and 0
    # (not NaN) for a class that is present but never predicted.
    fscore = _ratio(2 * tp, 2 * tp + fp + fn)
    return ClassScores(tp, fp, fn, precision, recall, fscore, _ratio(tp, tp + fp + fn))


class ConfusionMatrix:
    """Streaming (K, K) int64 confusion matrix over a set of label / prediction maps.

    Args:
        num_classes: K.
        ignore_index: label value that is not counted (void).
    """

    def __init__(self, num_classes: int, ignore_index: int = IGNORE_INDEX) -> None:
        if num_classes < 2:
            raise ValueError(f"num_classes must be >= 2, got {num_classes}")
        self.num_classes = int(num_classes)
        self.ignore_index = int(ignore_index)
        self.matrix = np.zeros((num_classes, num_classes), np.int64)

    def update(self, label: np.ndarray, prediction: np.ndarray) -> None:
        """Count one map (or a batch of maps).

        Args:
            label: (..., H, W) integer class ids; ``ignore_index`` is void.
            prediction: same shape, integer class ids in [0, K).

        Raises:
            ValueError: shapes differ, or a label / prediction is outside [0, K)
                (other than ``ignore_index``).
        """
        lab = np.asarray(label)
        pred = np.asarray(prediction)
        if lab.shape != pred.shape:
            raise ValueError(f"label {lab.shape} and prediction {pred.shape} differ in shape")
        keep = lab != self.ignore_index
        lab = lab[keep].astype(np.int64)
        pred = pred[keep].astype(np.int64)
        k = self.num_classes
        if lab.size and (lab.min() < 0 or lab.max() >= k):
            raise ValueError(f"label values must be in [0, {k}) or {self.ignore_index}, got "
                             f"{sorted(set(np.unique(lab).tolist()) - set(range(k)))}")
        if pred.size and (pred.min() < 0 or pred.max() >= k):
            raise ValueError(f"prediction values must be in [0, {k})")
        self.matrix += np.bincount(lab * k + pred, minlength=k * k).reshape(k, k)

    def merge(self, other: ConfusionMatrix) -> None:
        """Add another accumulator's counts (e.g. from another process)."""
        if other.matrix.shape != self.matrix.shape:
            raise ValueError(f"cannot merge a {other.matrix.shape} matrix into "
                             f"{self.matrix.shape}")
        self.matrix += other.matrix

    def scores(self, cls: int) -> ClassScores:
        """:func:`class_scores` of class ``cls``."""
        return class_scores(self.matrix, cls)

    @property
    def total(self) -> int:
        """Number of counted (non-void) pixels."""
        return int(self.matrix.sum())
