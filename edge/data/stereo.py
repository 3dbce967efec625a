"""Dense disparity from a rectified stereo pair with OpenCV's semi-global matcher."""

from __future__ import annotations

import cv2
import numpy as np

from edge.errors import InputError

__all__ = ["match_stereo"]


def match_stereo(left: np.ndarray, right: np.ndarray, *, max_disparity: int = 64,
                 block_size: int = 5) -> np.ndarray:
    """Left-view disparity of a rectified pair (StereoSGBM, 3-way mode).

    Args:
        left: (H, W, 3) uint8 RGB left image.
        right: (H, W, 3) uint8 RGB right image, same size.
        max_disparity: search range in pixels; rounded up to a multiple of 16.
        block_size: odd matching block size (3..11).

    Returns:
        (H, W) float32 disparity, pixels (1/16 px resolution); 0 where the
        matcher found no (unique, left-right consistent) match.

    Raises:
        InputError: mismatched or malformed images, bad parameters.
    """
    for name, img in (("left", left), ("right", right)):
        if not (isinstance(img, np.ndarray) and img.ndim == 3 and img.shape[2] == 3
                and img.dtype == np.uint8):
            raise InputError(f"{name} image must be (H, W, 3) uint8 RGB, got "
                             f"{getattr(img, 'shape', None)} {getattr(img, 'dtype', None)}")
    if left.shape != right.shape:
        raise InputError(f"stereo images differ in size: left {left.shape[:2]}, right "
                         f"{right.shape[:2]}; rectify both to the same size")
    if block_size < 3 or block_size % 2 == 0:
        raise InputError(f"block_size={block_size} must be odd and >= 3, e.g. 5")
    num = max(16, int(np.ceil(max_disparity / 16.0)) * 16)
    gl = cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    gr = cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
    area = block_size * block_size
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=num, blockSize=block_size, P1=8 * area, P2=32 * area,
        disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100, speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    raw = matcher.compute(gl, gr).astype(np.float32) * np.float32(1.0 / 16.0)
    raw[raw <= 0] = 0.0
    return raw
