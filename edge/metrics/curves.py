"""Precision-recall curves from streamed score histograms, and average precision.

A :class:`ScoreHistogram` keeps, for one class, two integer histograms of a
score (the class probability) over ``bins`` levels: one for the pixels of
that class (positives) and one for the other valid pixels (negatives).
Memory is ``2 x bins`` counters whatever the size of the set. Threshold
``k`` predicts "positive" for every pixel whose level is ``>= k``, so

    TP_k = sum(pos[k:]),  FP_k = sum(neg[k:]),  recall_k = TP_k / P,
    precision_k = TP_k / (TP_k + FP_k).

With probabilities binned by ``floor(p * bins)`` (1000 bins by default)
the curve has one point per bin edge ``k / bins``; pixels in one bin act as
tied scores.

Average precision:

- :func:`voc_ap` is the Pascal VOC (2010+) *all-point* AP: the area under
  the interpolated curve ``p_interp(r) = max_{r' >= r} p(r')``, summed over
  the recall steps, starting from recall 0 (BRIEF §9's AP).
- :func:`voc_ap_11` is the 11-point AP of VOC 2007 as the KITTI road devkit
  computes it: the mean over ``r in {0, 0.1, ..., 1}`` of the largest
  precision at recall ``>= r``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["PRCurve", "ScoreHistogram", "max_fscore", "max_iou", "voc_ap", "voc_ap_11"]


@dataclasses.dataclass(frozen=True)
class PRCurve:
    """A precision-recall curve ordered by decreasing threshold (increasing recall).

    Attributes:
        thresholds: (n,) float64 score thresholds (predict positive at ``>=``).
        precision: (n,) float64; NaN where nothing is predicted positive.
        recall: (n,) float64.
        tp, fp: (n,) int64 counts at each threshold.
        positives: number of positive pixels P.
    """

    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    positives: int

    def defined(self) -> PRCurve:
        """The points where precision is defined (something predicted positive)."""
        keep = np.isfinite(self.precision)
        return PRCurve(self.thresholds[keep], self.precision[keep], self.recall[keep],
                       self.tp[keep], self.fp[keep], self.positives)


def voc_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """Pascal VOC all-point average precision of a curve.

    Args:
        recall: (n,) recalls in [0, 1], non-decreasing (ordered by decreasing
            threshold); points with undefined precision must be removed.
        precision: (n,) precisions in [0, 1].

    Returns:
        AP in [0, 1]; NaN for an empty curve (no positives or no points).
    """
    r = np.asarray(recall, np.float64)
    p = np.asarray(precision, np.float64)
    if r.shape != p.shape or r.ndim != 1:
        raise ValueError(f"recall {r.shape} and precision {p.shape} must be equal 1-D arrays")
    if r.size == 0:
        return math.nan
    if np.any(np.diff(r) < 0):
        raise ValueError("recall must be non-decreasing (order points by decreasing threshold)")
    mrec = np.concatenate(([0.0], r, [1.0]))
    mpre = np.concatenate(([0.0], p, [0.0]))
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]  # the interpolated (upper) envelope
    step = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[step + 1] - mrec[step]) * mpre[step + 1]))


def voc_ap_11(recall: np.ndarray, precision: np.ndarray) -> float:
    """11-point AP as the KITTI road devkit computes it.

    Points where recall and precision are both 0 are dropped first (as the
    devkit does); for each ``r`` in ``numpy.arange(0, 1.1, 0.1)`` (the
    devkit's grid, floating point included) the largest precision at
    recall ``>= r`` is taken (0 when no point reaches ``r``); AP is their mean.
    """
    r = np.asarray(recall, np.float64)
    p = np.asarray(precision, np.float64)
    keep = np.isfinite(p) & ~((r == 0) & (p == 0))
    r, p = r[keep], p[keep]
    if r.size == 0:
        return math.nan
    grid = np.arange(0, 1.1, 0.1)
    return float(np.mean([p[r >= t].max() if np.any(r >= t) else 0.0 for t in grid]))


def max_fscore(recall: np.ndarray, precision: np.ndarray) -> tuple[float, int]:
    """Largest F-score ``2PR / (P + R)`` over the points of a curve, and its index.

    Returns (NaN, -1) when no point has a defined, non-zero F-score.
    """
    r = np.asarray(recall, np.float64)
    p = np.asarray(precision, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where((p + r) > 0, 2 * p * r / (p + r), np.nan)
    if not np.any(np.isfinite(f)):
        return math.nan, -1
    k = int(np.nanargmax(f))
    return float(f[k]), k


def max_iou(curve: PRCurve) -> tuple[float, float]:
    """Largest IoU ``TP / (P + FP)`` over the thresholds of a curve, and its threshold.

    The IoU of the class when "positive at ``>=`` threshold" decides it (the
    decision of :func:`edge.postprocess.class_map` at an operating point; the
    other classes do not change this class's IoU). The highest threshold wins a tie.

    Returns:
        ``(iou, threshold)``; ``(NaN, NaN)`` when the class has no positives.
    """
    if curve.positives == 0:
        return math.nan, math.nan
    iou = curve.tp / (curve.positives + curve.fp)
    k = int(np.argmax(iou))
    return float(iou[k]), float(curve.thresholds[k])


class ScoreHistogram:
    """Streamed positive / negative histograms of a score for one class.

    Args:
        bins: number of levels (1000 for the benchmark's AP, 256 for KITTI).
        threshold_scale: threshold ``k`` is the score ``k / threshold_scale``
            (default ``bins``: floor binning of scores in [0, 1]; KITTI uses
            255 with levels ``round(255 p)``).
    """

    def __init__(self, bins: int = 1000, threshold_scale: float | None = None) -> None:
        if bins < 2:
            raise ValueError(f"bins must be >= 2, got {bins}")
        self.bins = int(bins)
        self.threshold_scale = float(threshold_scale or bins)
        self.positives = np.zeros(self.bins, np.int64)
        self.negatives = np.zeros(self.bins, np.int64)

    def levels_of(self, scores: np.ndarray) -> np.ndarray:
        """Floor binning of scores in [0, 1]: ``clip(floor(s * bins), 0, bins - 1)``."""
        s = np.asarray(scores, np.float64)
        return np.clip(np.floor(s * self.bins), 0, self.bins - 1).astype(np.int64)

    def update(self, scores: np.ndarray, positive: np.ndarray,
               valid: np.ndarray | None = None) -> None:
        """Add pixels by score (floor binning).

        Args:
            scores: (...) float scores in [0, 1] (e.g. a class probability map).
            positive: (...) bool, True where the pixel belongs to the class.
            valid: (...) bool, pixels to count (default all).
        """
        self.update_levels(self.levels_of(scores), positive, valid)

    def update_levels(self, levels: np.ndarray, positive: np.ndarray,
                      valid: np.ndarray | None = None) -> None:
        """Add pixels already quantised to integer levels in [0, bins)."""
        lev = np.asarray(levels)
        pos = np.asarray(positive, bool)
        if lev.shape != pos.shape or (valid is not None and np.shape(valid) != lev.shape):
            raise ValueError(f"levels {lev.shape}, positive {pos.shape} and valid "
                             f"{None if valid is None else np.shape(valid)} must match")
        if valid is not None:
            v = np.asarray(valid, bool)
            lev, pos = lev[v], pos[v]
        else:
            lev, pos = lev.ravel(), pos.ravel()
        if lev.size and (lev.min() < 0 or lev.max() >= self.bins):
            raise ValueError(f"levels must be in [0, {self.bins})")
        self.positives += np.bincount(lev[pos], minlength=self.bins)
        self.negatives += np.bincount(lev[~pos], minlength=self.bins)

    def merge(self, other: ScoreHistogram) -> None:
        """Add another histogram's counts (same bins)."""
        if other.bins != self.bins:
            raise ValueError(f"cannot merge {other.bins} bins into {self.bins}")
        self.positives += other.positives
        self.negatives += other.negatives

    @property
    def num_positives(self) -> int:
        return int(self.positives.sum())

    def curve(self) -> PRCurve:
        """The precision-recall curve, one point per threshold, highest threshold first."""
        tp = np.cumsum(self.positives[::-1])
        fp = np.cumsum(self.negatives[::-1])
        n_pos = int(tp[-1])
        thresholds = np.arange(self.bins - 1, -1, -1, dtype=np.float64) / self.threshold_scale
        with np.errstate(invalid="ignore", divide="ignore"):
            precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), np.nan)
            recall = tp / n_pos if n_pos else np.full(self.bins, np.nan)
        return PRCurve(thresholds, precision.astype(np.float64), recall.astype(np.float64),
                       tp, fp, n_pos)

    def average_precision(self) -> float:
        """All-point VOC AP of :meth:`curve`; NaN when the class has no positives."""
        if self.num_positives == 0:
            return math.nan
        c = self.curve().defined()
        return voc_ap(c.recall, c.precision)
