"""tools/bench_selfsup.write_drives: several recorded drives read back as one synthetic dataset.

Reference: each drive written on its own by ``write_dataset(..., sequence=True)``; the merged
folder must hold exactly those frames (pixels and truth entries) under their own names.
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
    merged = open_dataset(_tool().write_drives(tmp_path / "all", SCENE, 5, 2, 7))
    assert not (tmp_path / "all.drives").exists()
    truth = json.loads((tmp_path / "all" / "truth.json").read_text())
    assert truth["drives"] == [7, 8] and truth["sequence"] is True
    names = []
    for k, seed in enumerate((7, 8)):               # 5 frames in 2 drives: 2 frames each
        ref_dir = write_dataset(tmp_path / f"ref{k}", SCENE, 2, seed, sequence=True).parent
        ref = open_dataset(ref_dir)
        ref_truth = json.loads((ref_dir / "truth.json").read_text())
        assert truth["frames"][2 * k:2 * k + 2] == ref_truth["frames"]
        for i in range(len(ref)):
            name = ref.names[i]
            got = merged[merged.names.index(name)]
            np.testing.assert_array_equal(got.rgb, ref[i].rgb)
            np.testing.assert_array_equal(got.label, ref[i].label)
            np.testing.assert_array_equal(got.depth, ref[i].depth)
            names.append(name)
    assert sorted(merged.names) == sorted(names) and len(set(names)) == 4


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
