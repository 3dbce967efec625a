"""Network outputs -> class probabilities, class map and overlays (numpy + OpenCV, no torch).

Logits are the raw network output (BRIEF §9); probabilities are their
softmax over the class axis. Upsampling to the source resolution is
bilinear on the probabilities (then argmax), so class borders are smooth
rather than blocky.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

__all__ = ["CLASS_COLOURS", "MASK_FILL", "class_map", "full_frame", "overlay", "softmax",
           "to_source_resolution"]

#: What ``full_frame`` puts outside a reader's crop: background in ``edge-run``'s
#: masks, 255 (ignore) in the label folders ``edge-label`` writes.
MASK_FILL = {"masks": 0, "labels": 255}

#: RGB colours of the GMRP classes in overlays: background (unchanged), drivable, anomaly.
CLASS_COLOURS: dict[int, tuple[int, int, int]] = {1: (0, 200, 70), 2: (230, 30, 30)}


def softmax(logits: np.ndarray, axis: int = 0) -> np.ndarray:
    """Numerically stable softmax; (K, H, W) or (N, K, H, W) float -> float32."""
    z = logits.astype(np.float32) - logits.max(axis=axis, keepdims=True)
    np.exp(z, out=z)
    z /= z.sum(axis=axis, keepdims=True)
    return z


def to_source_resolution(probs: np.ndarray, height: int, width: int) -> np.ndarray:
    """(K, h, w) probabilities -> (K, height, width), bilinear, renormalised."""
    if probs.shape[1:] == (height, width):
        return probs
    up = np.stack([cv2.resize(p, (width, height), interpolation=cv2.INTER_LINEAR)
                   for p in probs])
    up /= np.maximum(up.sum(axis=0, keepdims=True), 1e-12)
    return up.astype(np.float32, copy=False)


def class_map(probs: np.ndarray, operating_point: tuple[int, float] | None = None
              ) -> np.ndarray:
    """(K, H, W) probabilities or logits -> (H, W) uint8 class ids (K <= 256).

    Without ``operating_point``: argmax. With ``(a, t)`` (a model's
    :attr:`edge.metadata.ModelMetadata.operating_point`; ``probs`` must then be
    probabilities): class ``a`` where ``probs[a] >= t``, elsewhere the argmax of the
    other classes. That is the decision of the anomaly class's precision-recall
    curve at threshold ``t`` (:class:`edge.metrics.curves.ScoreHistogram`
    predicts positive at ``>=``), so its IoU there is the curve's.

    The first class wins a tie, as ``np.argmax``; a NaN never wins. One running
    maximum over the K planes: ``argmax(axis=0)`` of a (K, H, W) array walks K
    strided values per pixel and took 5.0 ms at 3 x 320 x 480 against 0.23 ms
    here (one thread): the inference stage's post-processing, on top of the
    geometry stage's ~20 ms of CPU per frame.
    """
    skip = None if operating_point is None else int(operating_point[0])
    planes = [k for k in range(probs.shape[0]) if k != skip]
    best = probs[planes[0]]
    ids = np.full(probs.shape[1:], planes[0], np.uint8)
    for k in planes[1:]:
        higher = probs[k] > best
        best = np.maximum(best, probs[k])
        ids *= ~higher
        ids += higher.view(np.uint8) * np.uint8(k)
    if operating_point is not None:
        ids[probs[skip] >= np.float32(operating_point[1])] = skip
    return ids


def full_frame(mask: np.ndarray, crop: Any, fill: int) -> np.ndarray:
    """A mask of a cropped frame at the size of the image as read, so it overlays its frame.

    Args:
        mask: (h, w) array of the cropped frame (class ids, confidences ...).
        crop: the frame's :class:`edge.data.frame.Crop`, or None (returned as is).
        fill: the value outside the crop (:data:`MASK_FILL`).

    Returns:
        (crop.height, crop.width) array of ``mask``'s dtype; the mask itself
        when there is no crop.

    Raises:
        ValueError: the mask's shape is not the crop's.
    """
    if crop is None:
        return mask
    if mask.shape[:2] != (crop.y1 - crop.y0, crop.x1 - crop.x0):
        raise ValueError(f"mask {mask.shape[:2]} does not fit the crop rows {crop.y0}:{crop.y1}, "
                         f"cols {crop.x0}:{crop.x1}")
    out = np.full((crop.height, crop.width) + mask.shape[2:], fill, mask.dtype)
    out[crop.y0:crop.y1, crop.x0:crop.x1] = mask
    return out


def overlay(rgb: np.ndarray, classes: np.ndarray, alpha: float = 0.45) -> np.ndarray:
    """Blend the class colours into an (H, W, 3) uint8 RGB image; returns a new image."""
    out = rgb.copy()
    for cls, colour in CLASS_COLOURS.items():
        mask = classes == cls
        if mask.any():
            blended = (1 - alpha) * out[mask].astype(np.float32) + alpha * np.asarray(colour)
            out[mask] = blended.astype(np.uint8)
    return out
