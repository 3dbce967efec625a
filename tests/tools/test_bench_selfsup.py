"""tools/bench_selfsup: several recorded drives, one folder each; truth on the labels' pixels.

Reference: each drive written on its own by ``write_dataset(..., sequence=True)``; the
bench's drive folders must hold exactly those frames (pixels and truth) under their names.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from edge.data.readers import open_dataset
from edge.data.synthetic import SceneConfig, write_dataset

ROOT = Path(__file__).resolve().parents[2]
SCENE = SceneConfig(height=24, width=32)


def _tool():
    spec = importlib.util.spec_from_file_location("bench_selfsup",
                                                  ROOT / "tools" / "bench_selfsup.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_selfsup"] = module
    spec.loader.exec_module(module)
    return module


def test_drives_are_the_sequences_of_their_seeds(tmp_path):
    drives = _tool().write_drives(tmp_path / "all", SCENE, 5, 2, 7)
    assert drives == [tmp_path / "all" / "drive000", tmp_path / "all" / "drive001"]
    for drive, seed in zip(drives, (7, 8)):          # 5 frames in 2 drives: 2 frames each
        got = open_dataset(drive)
        ref_dir = write_dataset(tmp_path / f"ref{seed}", SCENE, 2, seed, sequence=True).parent
        ref = open_dataset(ref_dir)
        truth = json.loads((drive / "truth.json").read_text())
        assert truth == json.loads((ref_dir / "truth.json").read_text())
        assert truth["sequence"] is True and truth["seed"] == seed
        assert got.names == ref.names and len(got) == 2
        for i in range(len(ref)):
            np.testing.assert_array_equal(got[i].rgb, ref[i].rgb)
            np.testing.assert_array_equal(got[i].label, ref[i].label)
            np.testing.assert_array_equal(got[i].depth, ref[i].depth)
    frames = _tool()._frames(drives)
    assert [f.name for f in frames] == open_dataset(drives[0]).names + \
        open_dataset(drives[1]).names


def test_more_drives_than_frames_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="need 1 <= drives <= frames"):
        _tool().write_drives(tmp_path / "all", SCENE, 2, 3, 0)


def test_truth_on_the_labels_pixels_keeps_their_ignore(tmp_path):
    import cv2

    rng = np.random.default_rng(0)
    for folder in ("geo", "truth"):
        (tmp_path / folder / "label").mkdir(parents=True)
    geo = rng.choice(np.array([0, 1, 2, 255], np.uint8), size=(6, 8))
    gt = rng.integers(0, 3, size=(6, 8), dtype=np.uint8)
    cv2.imwrite(str(tmp_path / "geo" / "label" / "f.png"), geo)
    cv2.imwrite(str(tmp_path / "truth" / "label" / "f.png"), gt)
    tool = _tool()
    every = tool._with_truth(tmp_path / "geo", tmp_path / "truth", tmp_path / "every")
    same = tool._with_truth(tmp_path / "geo", tmp_path / "truth", tmp_path / "same",
                            keep_ignore=True)
    read = lambda d: cv2.imread(str(d / "label" / "f.png"), cv2.IMREAD_UNCHANGED)  # noqa: E731
    np.testing.assert_array_equal(read(every), gt)
    np.testing.assert_array_equal(read(same), np.where(geo == 255, 255, gt))
