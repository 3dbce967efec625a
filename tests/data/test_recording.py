"""The recorded-dataset layout: files, units, camera.json, read back by the GMRP reader."""

from __future__ import annotations

import numpy as np
import pytest

from edge._kernels import kernels
from edge.data.readers import open_dataset
from edge.data.recording import depth_millimetres, read_camera, write_camera, write_sample
from edge.errors import InputError


def test_samples_and_camera_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (40, 60, 3), dtype=np.uint8)
    depth = rng.uniform(0.5, 20.0, (40, 60)).astype(np.float32)
    depth[:5] = 0.0
    depth[5, 4:7] = 70.0                                 # beyond 65.535 m: invalid
    label = rng.choice([0, 1, 2, 255], (40, 60)).astype(np.uint8)
    weak = np.where(label == 255, rng.choice([0, 1, 255], (40, 60)), 255).astype(np.uint8)
    n = write_sample(tmp_path, "f0", rgb, depth=depth, right=right, label=label, weak=weak)
    assert n == sum(p.stat().st_size for p in tmp_path.rglob("*.png"))
    intr = kernels.Intrinsics(50.0, 51.0, 30.5, 19.0, 0.1)
    write_camera(tmp_path, intr, "stereo", (2, 38, 4, 56))
    cam = read_camera(tmp_path)
    assert cam["sensor"] == "stereo" and cam["crop"] == [2, 38, 4, 56]
    frame = open_dataset(tmp_path)[0]
    assert frame.crop is not None and (frame.crop.height, frame.crop.width) == (40, 60)
    assert np.array_equal(frame.rgb, rgb[2:38, 4:56])
    assert np.array_equal(frame.right, right[2:38, 4:56])
    assert np.array_equal(frame.label, label[2:38, 4:56])
    assert np.array_equal(frame.weak, weak[2:38, 4:56])
    want = depth_millimetres(depth).astype(np.float32)[2:38, 4:56] * np.float32(1e-3)
    assert np.array_equal(frame.depth, want)
    assert frame.depth[3, 0] == 0.0                      # row 5, col 4: the 70 m pixel
    assert frame.intrinsics == intr.cropped(4, 2)
    assert frame.disparity[10, 10] == pytest.approx(intr.focal_baseline / frame.depth[10, 10])
    assert open_dataset(tmp_path, crop=None)[0].rgb.shape == (40, 60, 3)


def test_a_bad_camera_file_is_an_input_error(tmp_path):
    assert read_camera(tmp_path) is None
    (tmp_path / "camera.json").write_text('{"intrinsics": {"fx": 1}}')
    with pytest.raises(InputError, match="camera file"):
        read_camera(tmp_path)
