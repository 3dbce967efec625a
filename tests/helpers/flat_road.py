"""A flat road's exact disparity for the geometry rules' tests: ``d = -20 + 0.5 v``."""

from __future__ import annotations

import numpy as np

from edge._kernels import kernels

__all__ = ["H", "INTR", "W", "flat_road"]

H, W = 120, 160
#: The camera of the frames: fx = fy = 120 px, centred, B = 0.12 m (h_c ~ 0.24 m).
INTR = kernels.Intrinsics(120.0, 120.0, 79.5, 59.5, 0.12)


def flat_road() -> np.ndarray:
    """(H, W) float32 disparity, pixels: the road plane below the horizon (row 41), 0 above."""
    v = np.mgrid[0:H, 0:W][0].astype(np.float32)
    d = -20.0 + 0.5 * v
    return np.where(d > 0.5, d, 0).astype(np.float32)
