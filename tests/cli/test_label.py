"""edge-label end to end: record -> label -> train (tiny) -> eval on a small synthetic sequence."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from edge.cli.label import main as label_main
from edge.cli.run import main as run_main
from edge.cli.train import main as train_main
from edge.data.synthetic import SceneConfig, write_dataset
from edge.evaluation import EvalConfig, evaluate
from edge.geometry.labels import IGNORE


@pytest.mark.slow                 # ~24 s on 2 quiet cores (a tiny training and two evaluations)
def test_record_label_train_eval(tmp_path, capsys):
    rec, lab, run = tmp_path / "rec", tmp_path / "lab", tmp_path / "train"
    assert run_main(["--demo", "--frames", "8", "--size", "96x64", "--out", str(tmp_path / "r"),
                     "--no-video", "--record", str(rec), "--record-every", "2",
                     "--no-progress", "--quiet"]) == 0
    assert len(list((rec / "rgb").iterdir())) == 4
    capsys.readouterr()
    assert label_main([str(rec), "--out", str(lab), "--json", "--max-range", "6"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["frames"] == 4 and 0.2 < summary["labelled"] < 1.0
    assert summary["classes"]["drivable"] > 0.5
    labels = [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted((lab / "label").iterdir())]
    assert all(lb.shape == (64, 96) and set(np.unique(lb)) <= {0, 1, 2, IGNORE} for lb in labels)
    assert (lab / "right").is_dir()                 # a stereo recording stays stereo
    assert len(list((lab / "weak").iterdir())) == 4  # learnt at weak_weight below
    assert train_main(["--setup", "E", "--set", "depth=18", "--set", "width=16",
                       "--set", "dfm_groups=8", "--set", "input_height=64",
                       "--set", "input_width=96", "--data", str(lab), "--epochs", "1",
                       "--batch-size", "2", "--set", "val_fraction=0.25", "--out", str(run),
                       "--set", "weak_weight=0.2", "--no-progress", "--json"]) == 0
    ckpt = run / "last.pt"
    assert ckpt.is_file()
    # the ignored pixels are not scored: at the labels' own size the metrics count exactly
    # the labelled pixels of the label folder
    cfg = EvalConfig(resolution="source", batch=2)
    on_labels = evaluate(ckpt, lab, config=cfg)
    assert on_labels.metrics["pixels"] == sum(int((lb != IGNORE).sum()) for lb in labels)
    # and against ground truth on held-out synthetic scenes
    test = tmp_path / "test"
    write_dataset(test, SceneConfig(height=64, width=96), 2, seed=500)
    held_out = evaluate(ckpt, test, config=cfg)
    assert held_out.metrics["pixels"] == 2 * 64 * 96
    assert set(held_out.metrics["classes"]) == {"drivable", "anomaly"}


def test_bad_source_is_a_one_line_error(tmp_path, capsys):
    assert label_main([str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0]
    assert label_main([str(tmp_path), "--out", str(tmp_path / "o"), "--margin", "-1"]) == 2
