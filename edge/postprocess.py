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

__all__ = ["CLASS_COLOURS", "MASK_FILL", "OUTLINE_BAND", "class_map", "colour_outline",
           "full_frame", "overlay", "softmax", "to_source_resolution"]

#: What ``full_frame`` puts outside a reader's crop: background in ``edge-run``'s
#: masks, 255 (ignore) in the label folders ``edge-label`` writes.
MASK_FILL = {"masks": 0, "labels": 255}

#: Pixels of the network's input grid an anomaly may grow by in :func:`colour_outline`
#: (scaled to the frame's width; the cut may take off any of its pixels). The geometry mode's
#: ``colour_band`` (half a 9-pixel matching window); measured on the self-supervised
#: bench's drives (320 x 240 frames, networks at 256 x 192): the ring of 5 source
#: pixels it gives scored 0.715-0.720 anomaly IoU against 0.702-0.709 with 4.
OUTLINE_BAND = 4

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


def colour_outline(classes: np.ndarray, probs: np.ndarray, rgb: np.ndarray, anomaly: int,
                   input_width: int) -> np.ndarray:
    """A model's class map with each anomaly component's outline taken from the colour image.

    A network's anomaly probability is smooth across an object's edge (its
    output grid is coarser than the frame's, and no label bounds the outline
    the self-supervised labels leave at 255), so its anomalies come out as
    blobs fatter than the objects. Each anomaly component is cut by GrabCut
    (:func:`edge.geometry.colour.cut_by_colour`: the geometry mode's rule 6
    without its geometric tests): the cut may take off any of its pixels and
    add those of a ring of :data:`OUTLINE_BAND` input pixels scaled to the
    frame; pixels it takes off get the most probable other class. On the
    self-supervised bench's 48 held-out drive frames (``tools/bench_selfsup.py``,
    each model's ``best.pt`` at the threshold ``edge-train --set
    outline_point=true`` chose on held-out drives) it took the model trained on
    ground truth from 0.676 to 0.804 anomaly IoU (precision 0.82 -> 0.97) and the
    one trained on geometry and weak labels from 0.572 to 0.707 (0.78 -> 0.96),
    above the geometry mode that labelled its data (0.686).

    Args:
        classes: (H, W) uint8 class ids (:func:`class_map`).
        probs: (K, H, W) float class probabilities at the same size.
        rgb: (H, W, 3) uint8 RGB frame.
        anomaly: the anomaly class's index.
        input_width: the network's input width, pixels (scales the band).

    Returns:
        (H, W) uint8 class ids.
    """
    from edge.geometry.colour import cut_by_colour

    mask = classes == anomaly
    if not mask.any():
        return classes
    band = max(1, int(round(OUTLINE_BAND * classes.shape[1] / max(1, input_width))))
    cut = cut_by_colour(rgb, mask, band)
    out = classes.copy()
    off = mask & ~cut
    if off.any():
        out[off] = class_map(probs, (anomaly, 2.0))[off]  # a threshold no p reaches
    out[cut] = anomaly
    return out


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
