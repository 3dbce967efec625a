"""The benchmark's metrics (numpy only: no torch, no ONNX Runtime).

- :mod:`edge.metrics.confusion`: confusion matrix, per-class precision /
  recall / F-score / IoU.
- :mod:`edge.metrics.curves`: streamed score histograms, precision-recall
  curves, VOC all-point and 11-point AP, MaxF.
- :mod:`edge.metrics.segmentation`: the set-level accumulator and the
  metrics file of BRIEF §9 (mFsc, mIoU, mAP over drivable and anomaly).
- :mod:`edge.metrics.kitti`: the KITTI road protocol, perspective and
  bird's-eye view.
- :mod:`edge.metrics.uniformity`: the paper's road c_v per modality.
"""

from __future__ import annotations

from edge.metrics.confusion import IGNORE_INDEX, ClassScores, ConfusionMatrix, class_scores
from edge.metrics.curves import PRCurve, ScoreHistogram, max_fscore, voc_ap, voc_ap_11
from edge.metrics.kitti import BirdsEyeView, KittiRoadMetrics, road_scores
from edge.metrics.segmentation import (
    BENCHMARK_CLASSES,
    SegmentationMetrics,
    SegmentationResult,
    benchmark_class_indices,
    format_metrics_table,
)
from edge.metrics.uniformity import (
    CVStats,
    UniformityAccumulator,
    format_uniformity_table,
    modality_cv,
)

__all__ = [
    "BENCHMARK_CLASSES",
    "IGNORE_INDEX",
    "BirdsEyeView",
    "CVStats",
    "ClassScores",
    "ConfusionMatrix",
    "KittiRoadMetrics",
    "PRCurve",
    "ScoreHistogram",
    "SegmentationMetrics",
    "SegmentationResult",
    "UniformityAccumulator",
    "benchmark_class_indices",
    "class_scores",
    "format_metrics_table",
    "format_uniformity_table",
    "max_fscore",
    "modality_cv",
    "road_scores",
    "voc_ap",
    "voc_ap_11",
]
