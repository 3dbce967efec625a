"""Road c_v against hand values and the kernels' own c_v."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge._kernels import kernels
from edge.metrics import UniformityAccumulator, format_uniformity_table, modality_cv


def test_single_channel_by_hand():
    data = np.full((4, 5), 30.0, np.float32)
    data[0, :2] = 33.0
    mask = np.ones((4, 5), bool)
    mask[3] = False                                  # 15 pixels: 2 at 33, 13 at 30
    vals = np.array([33.0] * 2 + [30.0] * 13)
    s = modality_cv(data, mask)
    assert s.pixels == 15
    assert s.vector == pytest.approx(vals.std() / vals.mean())
    assert s.per_channel == pytest.approx((vals.std() / vals.mean(),))


def test_equals_kernels_coefficient_of_variation():
    rng = np.random.default_rng(0)
    data = (rng.normal(30, 0.4, (3, 20, 30))).astype(np.float32)
    data[1] = rng.normal(-1.0, 0.02, (20, 30))
    mask = rng.random((20, 30)) < 0.6
    s = modality_cv(data, mask)
    np.testing.assert_allclose(s.per_channel, kernels.coefficient_of_variation(data, mask),
                               rtol=1e-6)


def test_vector_cv_of_normals():
    # normals tilted +-t about the up vector (0, -1, 0): spread t / 1 in x only
    t = 0.01
    normals = np.zeros((3, 2, 2), np.float32)
    normals[0] = [[t, -t], [t, -t]]
    normals[1] = -math.sqrt(1 - t * t)
    s = modality_cv(normals, np.ones((2, 2), bool))
    assert s.vector == pytest.approx(t / math.sqrt(1 - t * t), rel=1e-5)
    assert math.isinf(s.per_channel[0])                  # mean nx = 0


def test_empty_mask_and_report():
    s = modality_cv(np.ones((1, 3, 3)), np.zeros((3, 3), bool))
    assert s.pixels == 0 and math.isnan(s.vector)
    acc = UniformityAccumulator()
    acc.add("tdisp", s)                                  # skipped
    acc.add("tdisp", modality_cv(np.array([[30.0, 31.0]]), np.ones((1, 2), bool)))
    r = acc.result()
    assert r["tdisp"]["frames"] == 1
    assert r["tdisp"]["cv"] == pytest.approx(0.5 / 30.5)
    table = format_uniformity_table(r, delta=30.0, paper={"tdisp": 0.005})
    assert "tdisp" in table and "0.005" in table and "delta = 30" in table
