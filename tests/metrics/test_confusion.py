"""Confusion-matrix scores against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge.metrics import ConfusionMatrix, SegmentationMetrics, class_scores

LABEL = np.array([[0, 0, 1, 1], [1, 2, 2, 255]], np.uint8)
PRED = np.array([[0, 1, 1, 1], [2, 2, 0, 1]], np.uint8)


def test_matrix_counts_and_ignores_void():
    cm = ConfusionMatrix(3)
    cm.update(LABEL, PRED)
    np.testing.assert_array_equal(cm.matrix, [[1, 1, 0], [0, 2, 1], [1, 0, 1]])
    assert cm.total == 7


def test_scores_by_hand():
    cm = ConfusionMatrix(3)
    cm.update(LABEL, PRED)
    d = cm.scores(1)   # TP 2, FP 1, FN 1
    assert (d.tp, d.fp, d.fn) == (2, 1, 1)
    assert d.precision == pytest.approx(2 / 3)
    assert d.recall == pytest.approx(2 / 3)
    assert d.fscore == pytest.approx(2 / 3)
    assert d.iou == pytest.approx(0.5)
    a = cm.scores(2)   # TP 1, FP 1, FN 1
    assert (a.precision, a.recall, a.fscore) == pytest.approx((0.5, 0.5, 0.5))
    assert a.iou == pytest.approx(1 / 3)


def test_asymmetric_matrix_by_hand():
    m = np.array([[50, 3, 2], [4, 30, 6], [1, 9, 10]])
    s = class_scores(m, 2)     # TP 10, FP 8, FN 10
    p, r = 10 / 18, 10 / 20
    assert s.precision == pytest.approx(p)
    assert s.recall == pytest.approx(r)
    assert s.fscore == pytest.approx(2 * p * r / (p + r))
    assert s.iou == pytest.approx(10 / 28)


def test_absent_class_is_nan_and_missed_class_scores_zero():
    m = np.array([[5, 0, 0], [0, 5, 0], [0, 0, 0]])
    s = class_scores(m, 2)
    assert math.isnan(s.precision) and math.isnan(s.iou) and math.isnan(s.fscore)
    m = np.array([[5, 0, 0], [0, 5, 0], [3, 0, 0]])   # present, never predicted
    s = class_scores(m, 2)
    assert math.isnan(s.precision)
    assert s.recall == 0.0 and s.fscore == 0.0 and s.iou == 0.0


def test_streaming_equals_one_shot_and_merge():
    rng = np.random.default_rng(0)
    labels = rng.integers(0, 3, (6, 8, 9)).astype(np.uint8)
    preds = rng.integers(0, 3, (6, 8, 9)).astype(np.uint8)
    one = ConfusionMatrix(3)
    one.update(labels, preds)
    a, b = ConfusionMatrix(3), ConfusionMatrix(3)
    for i in range(3):
        a.update(labels[i], preds[i])
    for i in range(3, 6):
        b.update(labels[i], preds[i])
    a.merge(b)
    np.testing.assert_array_equal(a.matrix, one.matrix)


def test_out_of_range_labels_are_refused():
    cm = ConfusionMatrix(3)
    with pytest.raises(ValueError, match="label values"):
        cm.update(np.array([[3]]), np.array([[0]]))
    with pytest.raises(ValueError, match="shape"):
        cm.update(np.zeros((2, 2)), np.zeros((2, 3)))


def test_benchmark_means_exclude_background():
    probs = np.zeros((3,) + LABEL.shape, np.float32)
    for c in range(3):
        probs[c][PRED == c] = 1.0
    m = SegmentationMetrics(("background", "drivable", "anomaly"))
    m.update(probs, LABEL)
    r = m.result()
    assert r.miou == pytest.approx((0.5 + 1 / 3) / 2)
    assert r.mfscore == pytest.approx((2 / 3 + 0.5) / 2)
    j = r.to_json(setup="E", dataset="unit")
    assert j["classes"]["drivable"]["iou"] == pytest.approx(50.0)
    assert j["classes"]["anomaly"]["precision"] == pytest.approx(50.0)
    assert j["miou"] == pytest.approx(100 * (0.5 + 1 / 3) / 2, abs=1e-3)
    assert set(j) >= {"setup", "dataset", "classes", "mfscore", "miou", "map"}


def test_class_without_ground_truth_is_left_out_of_the_means():
    label = np.array([[0, 1, 1, 0]], np.uint8)                 # no anomaly pixels
    probs = np.zeros((3, 1, 4), np.float32)
    probs[[0, 1, 1, 2], 0, [0, 1, 2, 3]] = 1.0                 # one false anomaly
    m = SegmentationMetrics(("background", "drivable", "anomaly"))
    m.update(probs, label)
    r = m.result()
    assert all(math.isnan(v) for v in r.classes["anomaly"].values())
    assert r.miou == pytest.approx(r.classes["drivable"]["iou"]) == pytest.approx(1.0)
    assert r.to_json(setup="A", dataset="x")["classes"]["anomaly"]["iou"] is None


def test_an_operating_point_counts_the_threshold_decision_and_the_curve_finds_the_best():
    """The confusion at ``(anomaly, t)`` against a numpy reference of the rule, and
    ``best_threshold`` against a brute-force search over the bin edges."""
    from edge.postprocess import softmax

    rng = np.random.default_rng(7)
    label = rng.integers(0, 3, (2, 40, 50))
    label[:, :3] = 255
    onehot = np.eye(3)[label.clip(0, 2)].transpose(0, 3, 1, 2)
    logits = rng.normal(0, 1, (2, 3, 40, 50)) + 2.0 * onehot
    probs = softmax(logits.astype(np.float32), axis=1)
    m = SegmentationMetrics(["background", "drivable", "anomaly"], bins=100,
                            operating_point=(2, 0.6))
    m.update(probs, label)
    ref = np.where(probs[:, 2] >= np.float32(0.6), 2, np.where(probs[:, 1] > probs[:, 0], 1, 0))
    valid = label != 255
    expected = np.zeros((3, 3), np.int64)
    np.add.at(expected, (label[valid], ref[valid]), 1)
    res = m.result()
    np.testing.assert_array_equal(res.confusion, expected)
    t_iou = {}
    for k in range(100):
        t = k / 100
        pred = probs[:, 2] >= t
        truth = label == 2
        t_iou[t] = (pred & truth & valid).sum() / ((pred | truth) & valid).sum()
    best_iou, best_t = res.best_threshold["anomaly"]
    assert best_iou == pytest.approx(max(t_iou.values()), abs=1e-9)
    assert t_iou[round(best_t, 2)] == pytest.approx(best_iou, abs=1e-9)
    out = res.to_json(setup="E", dataset="d")
    assert out["decision"] == {"class": "anomaly", "threshold": 0.6}
    assert out["best_threshold"]["anomaly"]["iou"] == pytest.approx(100 * best_iou, abs=1e-3)
    assert SegmentationMetrics(["b", "drivable", "anomaly"]).result().to_json(
        setup="E", dataset="d")["decision"] == "argmax"
