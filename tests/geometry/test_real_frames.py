"""The geometry mode on the two real GMRP frames (D415 depth) against their labels.

The issue's accept figures: drivable IoU >= 0.85 on each frame, anomaly IoU >= 0.35
pooled over both, anomaly precision >= 0.5 on each. No threshold was set on these
frames (``edge.geometry.anomaly``, ``edge.geometry.colour``).
"""

from __future__ import annotations

import numpy as np

from edge.data.readers import open_dataset
from edge.pipeline import Pipeline
from tests.helpers.shared_data import gmrp_dir


def _confusion(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    keep = truth < 3
    return np.bincount(truth[keep].astype(np.int64) * 3 + pred[keep],
                       minlength=9).reshape(3, 3)


def _iou(c: np.ndarray, k: int) -> float:
    return float(c[k, k] / (c[k].sum() + c[:, k].sum() - c[k, k]))


def test_geometry_mode_on_the_real_frames_meets_the_accept_figures(record_property):
    ds = open_dataset(gmrp_dir())
    pipe = Pipeline()
    pooled = np.zeros((3, 3), np.int64)
    for i in range(len(ds)):
        frame = ds[i]
        c = _confusion(pipe.process_frame(frame).classes, frame.label)
        pooled += c
        precision = float(c[2, 2] / c[:, 2].sum())
        record_property(f"{frame.name}_drivable_iou", round(_iou(c, 1), 4))
        record_property(f"{frame.name}_anomaly_precision", round(precision, 4))
        assert _iou(c, 1) >= 0.85, frame.name
        assert precision >= 0.5, frame.name
    record_property("pooled_anomaly_iou", round(_iou(pooled, 2), 4))
    assert _iou(pooled, 2) >= 0.35
