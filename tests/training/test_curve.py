"""The training curve PNG and its rows."""

from __future__ import annotations

import cv2
import numpy as np

from edge.training.curve import curve_rows, plot_training_curve

HISTORY = [
    {"event": "epoch", "epoch": 1, "train_loss": 1.0, "lr": 0.01, "best": False},
    {"event": "epoch", "epoch": 2, "train_loss": 0.6, "lr": 0.0095, "best": True,
     "val": {"miou": 40.0, "classes": {"drivable": {"iou": 70.0}, "anomaly": {"iou": 10.0}}}},
    {"event": "epoch", "epoch": 3, "train_loss": 0.5, "lr": 0.009, "best": False,
     "val": {"miou": 38.0, "classes": {"drivable": {"iou": 71.0}, "anomaly": {"iou": 5.0}}}},
]


def test_rows_carry_loss_and_the_validated_epochs_only():
    rows = curve_rows(HISTORY)
    assert [r["epoch"] for r in rows] == [1, 2, 3]
    assert [r["miou"] for r in rows] == [None, 40.0, 38.0]
    assert [r.get("iou_anomaly") for r in rows] == [None, 10.0, 5.0]
    assert [r["best"] for r in rows] == [False, True, False]


def _has_colour(image_bgr, rgb_hex, tol=40):
    r, g, b = (int(rgb_hex[i:i + 2], 16) for i in (1, 3, 5))
    diff = np.abs(image_bgr.astype(int) - np.array([b, g, r])).sum(axis=2)
    return int((diff < tol).sum())


def test_png_draws_the_class_curves(tmp_path):
    path = plot_training_curve(HISTORY, tmp_path / "curve.png", title="t")
    image = cv2.imread(str(path))
    assert image is not None and image.shape == (480, 720, 3)      # 6 x 4 in at 120 dpi
    assert _has_colour(image, "#00a846") > 50 and _has_colour(image, "#e61e1e") > 50
    no_val = [{k: v for k, v in r.items() if k != "val"} for r in HISTORY]
    bare = cv2.imread(str(plot_training_curve(no_val, tmp_path / "bare.png")))
    assert _has_colour(bare, "#e61e1e") == 0                       # nothing validated
    assert plot_training_curve([], tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bare.png", "curve.png"]
