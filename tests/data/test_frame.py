"""edge/data/frame.py: the Frame contract (shapes, dtypes) and the pose rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest

import kernels
from edge.data.frame import CameraPose, Frame
from edge.errors import InputError

INTR = kernels.Intrinsics(100.0, 100.0, 15.5, 11.5, 0.1)


def test_a_valid_frame():
    f = Frame(name="x", rgb=np.zeros((24, 32, 3), np.uint8), intrinsics=INTR,
              disparity=np.zeros((24, 32), np.float32), label=np.zeros((24, 32), np.uint8))
    assert f.shape == (24, 32) and f.right is None and f.truth is None


@pytest.mark.parametrize("field, value, words", [
    ("rgb", np.zeros((24, 32), np.uint8), "rgb must be"),
    ("rgb", np.zeros((24, 32, 3), np.float32), "rgb must be"),
    ("depth", np.zeros((24, 32), np.float64), "depth must be"),
    ("disparity", np.zeros((20, 32), np.float32), "disparity must be"),
    ("label", np.zeros((24, 32), np.int32), "label must be"),
    ("right", np.zeros((24, 31, 3), np.uint8), "right must be"),
])
def test_mismatched_arrays_are_rejected(field, value, words):
    kwargs = {"name": "bad", "rgb": np.zeros((24, 32, 3), np.uint8), "intrinsics": INTR,
              field: value}
    with pytest.raises(InputError, match=words):
        Frame(**kwargs)


def test_pose_rotation_conventions():
    level = CameraPose(0, 0, 1.0, 0, 0, 0).rotation()
    np.testing.assert_allclose(level @ [0, 0, 1], [0, 1, 0], atol=1e-12)   # looks along +y
    np.testing.assert_allclose(level @ [0, 1, 0], [0, 0, -1], atol=1e-12)  # image down = down
    down = CameraPose(0, 0, 1.0, 0, 0.2, 0).rotation() @ [0, 0, 1]
    assert down[2] == pytest.approx(-math.sin(0.2))                         # pitch > 0 looks down
    r = CameraPose(0, 0, 1.0, 0.3, 0.1, -0.05).rotation()
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
