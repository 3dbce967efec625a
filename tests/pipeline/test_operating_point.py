"""A model's operating point (an anomaly probability threshold): edge-eval and edge-run
apply it, the precision-recall curve finds it, and it travels in the ONNX metadata."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

from edge.data.readers import open_dataset
from edge.evaluation import EvalConfig, evaluate
from edge.pipeline import Pipeline
from edge.pipeline.app import pipeline_config
from edge.postprocess import class_map, colour_outline


def _with_point(src, dst, threshold: float, key: str = "anomaly_prob"):
    """A copy of an ONNX model whose metadata carries ``anomaly_prob`` (or ``key``)."""
    model = onnx.load(str(src))
    props = {p.key: p.value for p in model.metadata_props}
    props[key] = str(threshold)
    onnx.helper.set_model_props(model, props)
    onnx.save(model, str(dst))
    return dst


def _eval(model, data, decision="model"):
    cfg = EvalConfig(batch=8, limit=16, overlays=0, decision=decision)
    return evaluate(model, data, config=cfg).metrics


def test_eval_at_the_curves_best_threshold_scores_the_curves_iou(smoke_model, tmp_path):
    base = _eval(smoke_model.onnx, smoke_model.test_dir, "argmax")
    best = base["best_threshold"]["anomaly"]
    assert base["decision"] == "argmax" and 0 < best["threshold"] < 1
    at = _eval(smoke_model.onnx, smoke_model.test_dir, str(best["threshold"]))
    assert at["decision"] == {"class": "anomaly", "threshold": best["threshold"]}
    # the confusion counted at the threshold (class_map) = the curve's count at it
    assert at["classes"]["anomaly"]["iou"] == pytest.approx(best["iou"], abs=0.01)
    for t in (0.2, 0.5, 0.8):
        other = _eval(smoke_model.onnx, smoke_model.test_dir, str(t))
        assert other["classes"]["anomaly"]["iou"] <= best["iou"] + 0.01
    assert at["classes"]["anomaly"]["ap"] == base["classes"]["anomaly"]["ap"]
    assert at["map"] == base["map"]
    # a model carrying the point gets it by default, and argmax when asked
    carried = _with_point(smoke_model.onnx, tmp_path / "m.onnx", best["threshold"])
    assert _eval(carried, smoke_model.test_dir)["classes"] == at["classes"]
    assert _eval(carried, smoke_model.test_dir, "argmax")["classes"] == base["classes"]


def test_the_pipeline_decides_at_the_models_point(smoke_model, tmp_path):
    carried = _with_point(smoke_model.onnx, tmp_path / "m.onnx", 0.15)
    frame = open_dataset(smoke_model.test_dir)[0]
    pipe = Pipeline(carried, precompile=False)
    assert pipe.decision == (2, 0.15)
    assert pipe.describe()["decision"] == {"class": "anomaly", "threshold": 0.15}  # run.yaml
    got = pipe.process_frame(frame)
    np.testing.assert_array_equal(got.classes, class_map(got.probabilities, (2, 0.15)))
    plain = Pipeline(carried, precompile=False, config=pipeline_config({"decision": "argmax"}))
    assert plain.decision is None and plain.describe()["decision"] == "argmax"
    argmax = plain.process_frame(frame)
    np.testing.assert_array_equal(argmax.classes, argmax.probabilities.argmax(0))
    # a low threshold paints more anomaly than argmax
    assert (got.classes == 2).sum() > (argmax.classes == 2).sum()


def test_the_pipeline_cuts_outlines_by_colour_at_the_models_outline_point(smoke_model,
                                                                          tmp_path):
    carried = _with_point(_with_point(smoke_model.onnx, tmp_path / "a.onnx", 0.15),
                          tmp_path / "m.onnx", 0.3, "outline_prob")
    frame = open_dataset(smoke_model.test_dir)[0]
    pipe = Pipeline(carried, precompile=False)
    assert pipe.decision == (2, 0.3) and pipe.outline
    assert pipe.describe()["outline"] == "colour"                        # run.yaml
    got = pipe.process_frame(frame)
    width = pipe.metadata.input_width
    cut = colour_outline(class_map(got.probabilities, (2, 0.3)), got.probabilities, frame.rgb,
                         2, width)
    np.testing.assert_array_equal(got.classes, cut)
    assert (got.classes != class_map(got.probabilities, (2, 0.3))).any()
    plain = Pipeline(carried, precompile=False, config=pipeline_config({"outline": "none"}))
    assert plain.decision == (2, 0.15) and not plain.outline
    assert plain.describe()["outline"] == "none"
    out = plain.process_frame(frame)
    np.testing.assert_array_equal(out.classes, class_map(out.probabilities, (2, 0.15)))
