"""edge-label's library: the label folder's format, the ignore value, the crop, the summary."""

from __future__ import annotations

import json

import cv2
import numpy as np

from edge.data.readers import open_dataset
from edge.geometry.labels import IGNORE, LabelConfig
from edge.pipeline.app import SourceSpec
from edge.pipeline.labeler import label_source
from tests.helpers.shared_data import gmrp_dir


def _read(path):
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def test_real_gmrp_frames_are_labelled_at_their_own_size(tmp_path):
    out = tmp_path / "lab"
    summary = label_source(SourceSpec("path", gmrp_dir()), out, labels=LabelConfig())
    assert summary["frames"] == 2 and summary["ignore_value"] == IGNORE
    counts = np.zeros(256, np.int64)
    weak_px = 0
    for name in ("sample1", "sample2"):
        label = _read(out / "label" / f"{name}.png")
        truth = _read(gmrp_dir() / f"{name}_label.png")
        assert label.shape == truth.shape == (720, 1280) and label.dtype == np.uint8
        assert _read(out / "rgb" / f"{name}.png").shape == (720, 1280, 3)
        assert _read(out / "depth_u16" / f"{name}.png").dtype == np.uint16
        conf = _read(out / "confidence" / f"{name}.png")
        assert conf.shape == label.shape and not conf[label == IGNORE].any()
        weak = _read(out / "weak" / f"{name}.png")                 # only where label abstains
        assert weak.shape == label.shape and (weak[label != IGNORE] == IGNORE).all()
        assert set(np.unique(weak)) <= {0, 1, IGNORE} and (weak != IGNORE).any()
        assert (weak[:, :180] == IGNORE).all()
        weak_px += int((weak != IGNORE).sum())
        # the reader's side crop (rows 0:690, cols 180:1100) is 255 in the labels
        assert (label[:, :180] == IGNORE).all() and (label[:, 1100:] == IGNORE).all()
        assert (label[690:] == IGNORE).all()
        assert set(np.unique(label)) == {0, 1, 2, IGNORE}
        # where geometry makes a claim it agrees with the human labels (measured 0.986, 0.994)
        kept = label != IGNORE
        assert (label[kept] == truth[kept]).mean() > 0.95
        counts += np.bincount(label.ravel(), minlength=256)
    total = counts.sum()
    assert abs(summary["ignored"] - counts[IGNORE] / total) < 1e-9
    assert abs(summary["labelled"] + summary["ignored"] - 1.0) < 1e-9
    assert abs(summary["weak"] - weak_px / total) < 1e-9 and summary["weak"] < summary["ignored"]
    kept = total - counts[IGNORE]
    assert abs(summary["classes"]["anomaly"] - counts[2] / kept) < 1e-9
    assert json.loads((out / "summary.json").read_text())["frames"] == 2
    assert (out / "label.yaml").is_file()
    # the folder reads back as the source did: the crop and intrinsics from camera.json
    src, back = open_dataset(gmrp_dir()), open_dataset(out)
    a, b = src[0], back[0]
    assert b.rgb.shape == a.rgb.shape and b.crop == a.crop
    assert b.intrinsics == a.intrinsics
    assert np.array_equal(b.rgb, a.rgb)
    assert np.abs(b.depth - a.depth).max() < 6e-4          # metres: millimetre rounding
    assert set(np.unique(b.label)) <= {0, 1, 2, IGNORE}
    assert b.weak is not None and b.weak.shape == b.label.shape
