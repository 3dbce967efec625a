"""Rule 6 of the geometry mode: an anomaly's outline from the colour image (GrabCut).

Depth edges bleed; colour edges are sharp. A depth camera's disparity (the
RealSense D400's in-camera stereo, like SGBM on a pair) is computed over a
matching window, so a foreground object's disparity spreads over the
background beside it by up to half a window, and depth registered to the
colour camera adds its own calibration offset. The hole beside an obstacle
is background the second camera cannot see. So the anomaly rules 1-4
(:mod:`edge.geometry.anomaly`) give where an obstacle is, and the colour
image gives its outline:

- Each anomaly component is cut from its surroundings by OpenCV's GrabCut
  (Rother et al. 2004: colour GMMs of object and background, a graph cut
  along colour edges) in its bounding box grown by 3 bands: its pixels
  start as *probably object*, a band around it as *probably background*,
  the rest of the box as background. The cut may take off any of its pixels
  and add any of the band's.
- The band is what the geometry cannot place: an obstacle's base, up to
  ``anomaly_sigmas`` noise sigmas above the road, is not told from the road
  by its disparity, and at the road's disparity gain per image row
  (``a1 cos(roll)``) it spans ``anomaly_sigmas * sigma_d / slope`` rows (14
  rows for GMRP's D415 at its 0.75 px floor, up to 8 on the rendered SGBM
  scenes). At least ``colour_band`` pixels (4: half a 9-pixel matching
  window, the bleed of a window-based matcher), at most the component's own
  size.
- A component whose cut holds none of its strong pixels, or less than
  ``min_area`` cm^2, does not stand out from the road in colour either.
  It is kept (unrefined) only when it is *geometrically sure*: its strong
  pixels depart from the road by a median of ``sure_sigmas`` (5) noise
  sigmas. The sensor's noise is spatially correlated (a D415's depth error
  is smooth over tens of pixels; SGBM's over its window and penalties), so
  a frame holds only some thousand independent samples, not one per pixel:
  a 3-sigma excursion (1.3e-3 per sample) is then about one blob of
  hundreds of pixels per frame, which rules 1-4 cannot tell from a small
  obstacle, while a 5-sigma one (2.9e-7) is about one in three thousand
  frames. GMRP sample1's 3.5 cm dip beside the wall (a median of 3.9
  sigmas) is such a blob; the rendered scenes' potholes, textured like
  the road around them, depart by 5-12 sigmas and stay.

The cost: an object that looks like the road and departs by less than 5
sigmas is missed; a robot that prefers false alarms turns the rule off
with ``geometry.colour_refine=false``. Measured on SGBM disparities of
rendered scenes (320 x 240), off -> on: 40 held-out seeds anomaly IoU
0.540 -> 0.629 (precision 0.79 -> 0.91); 48 frames of two rendered drives
(the self-supervised bench's scenes) 0.337 -> 0.330 (precision 0.71 ->
0.85); about 9 ms more per frame (27 vs 18 ms), 42 ms on GMRP's 920 x 690
frames (116 vs 74 ms).
Tested by ``tests/geometry/test_colour.py`` and, on the two real GMRP
frames, ``tests/geometry/test_real_frames.py``.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np

__all__ = ["cut_by_colour", "refine_by_colour"]

#: GrabCut iterations: 2 scored as 4 did (within 0.01, rendered scenes and GMRP) at
#: three quarters of the time (GrabCut costs about 1 us per box pixel at 4).
ITERATIONS = 2


def refine_by_colour(rgb: np.ndarray, anomaly: np.ndarray, strong: np.ndarray, geo: Any,
                     cfg: Any) -> np.ndarray:
    """The anomaly mask with each component's outline taken from the colour image.

    Args:
        rgb: (H, W, 3) uint8 RGB image the disparity is registered to.
        anomaly: (H, W) bool, the anomalies of rules 1-4.
        strong: (H, W) bool, their strong pixels (rule 2).
        geo: the frame's :class:`edge.geometry.noise.RoadGeometry` (``residual``
            and ``sigma_d`` pixels, ``area`` cm^2 per pixel).
        cfg: the :class:`edge.geometry.segment.GeometryConfig` (``colour_band``
            pixels, ``min_area`` cm^2, ``anomaly_sigmas`` and ``sure_sigmas``).

    Returns:
        (H, W) bool, the refined anomaly mask.
    """
    h, w = anomaly.shape
    n, labels, stats, _ = cv2.connectedComponentsWithStats(anomaly.view(np.uint8))
    out = np.zeros((h, w), bool)
    slope = _row_slope(geo.road_disparity)
    floor = max(cfg.min_area, 1e-9)
    for k in range(1, n):
        x, y, bw, bh = (int(v) for v in stats[k, :4])
        box = (slice(y, y + bh), slice(x, x + bw))
        sigma = float(np.median(geo.sigma_d[box][labels[box] == k]))
        window, comp, cut = _cut(rgb, labels, stats, k, _band(cfg, sigma, slope, max(bw, bh)))
        if (cut & strong[window]).any() and geo.area[window][cut].sum() >= floor:
            out[window] |= cut
        elif _sure(comp & strong[window], geo, window, cfg.sure_sigmas):
            out[window] |= comp
    return out


def cut_by_colour(rgb: np.ndarray, mask: np.ndarray, band: int) -> np.ndarray:
    """Each component of ``mask`` cut from its surroundings by colour (the cut of rule 6).

    The outline of a network's anomaly mask (:func:`edge.postprocess.colour_outline`):
    each component starts as probable object, a ``band``-pixel ring around it as
    probable background (``band`` capped at the component's bounding box's longer
    side) and the rest of its box grown by 3 bands as background, as in
    :func:`refine_by_colour`. Unlike the geometry's components, a component whose cut
    comes out empty is kept as it is: the network, not the colour, decided it exists.

    Args:
        rgb: (H, W, 3) uint8 RGB image the mask belongs to.
        mask: (H, W) bool.
        band: pixels a component may grow by, >= 1 (the cut may take off any of its own).

    Returns:
        (H, W) bool.
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8))
    out = np.zeros(mask.shape, bool)
    for k in range(1, n):
        size = int(max(stats[k, 2], stats[k, 3]))
        window, comp, cut = _cut(rgb, labels, stats, k, int(max(1, min(band, size))))
        out[window] |= cut if cut.any() else comp
    return out


def _cut(rgb: np.ndarray, labels: np.ndarray, stats: np.ndarray, k: int, band: int
         ) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray]:
    """``(window, component, cut)`` of component ``k`` of ``labels`` (OpenCV's
    connected components and their ``stats``): its bounding box grown by 3 bands,
    its mask there and GrabCut's object pixels there (:func:`_grabcut`)."""
    h, w = labels.shape
    x, y, bw, bh = (int(v) for v in stats[k, :4])
    m = 3 * band
    window = (slice(max(0, y - m), min(h, y + bh + m)), slice(max(0, x - m), min(w, x + bw + m)))
    comp = labels[window] == k
    return window, comp, _grabcut(cv2.cvtColor(rgb[window], cv2.COLOR_RGB2BGR), comp, band)


def _sure(seeds: np.ndarray, geo: Any, window: tuple[slice, slice], sigmas: float) -> bool:
    """Whether a component's strong pixels (``seeds``, in ``window``) depart by a median of
    at least ``sigmas`` noise sigmas."""
    z = np.abs(geo.residual[window][seeds]) / np.maximum(geo.sigma_d[window][seeds],
                                                         np.float32(1e-6))
    return bool(z.size) and float(np.median(z)) >= sigmas


def _row_slope(road_disparity: np.ndarray) -> float:
    """The road model's disparity gain per image row, pixels (``a1 cos(roll)``)."""
    h, w = road_disparity.shape
    return float(road_disparity[-1, w // 2] - road_disparity[0, w // 2]) / max(1, h - 1)


def _band(cfg: Any, sigma_d: float, slope: float, size: int) -> int:
    """Pixels the outline may move: the unseen base, at least ``colour_band``, at most ``size``.

    An obstacle's base, up to ``anomaly_sigmas`` noise sigmas above the road,
    is not told from the road by its disparity; at ``slope`` disparity pixels
    of road per image row it spans ``anomaly_sigmas * sigma_d / slope`` rows.
    The outline moves by no more than the component's own size (its bounding
    box's longer side, pixels).
    """
    band = float(cfg.colour_band)
    if slope > 0:
        band = max(band, math.ceil(cfg.anomaly_sigmas * sigma_d / slope))
    return int(max(1, min(band, size)))


def _grabcut(bgr: np.ndarray, comp: np.ndarray, band: int) -> np.ndarray:
    """(h, w) bool: GrabCut's object pixels in a box, from a component's mask.

    ``comp`` starts as probable object, its dilation by ``band`` pixels minus
    it as probable background, the rest of the box as background. Seeded
    (OpenCV's GMM initialisation draws from its global RNG) so a frame gives
    one answer.
    """
    kernel = np.ones((2 * band + 1, 2 * band + 1), np.uint8)
    ring = cv2.dilate(comp.view(np.uint8), kernel).view(bool)
    mask = np.full(comp.shape, cv2.GC_BGD, np.uint8)
    mask[ring] = cv2.GC_PR_BGD
    mask[comp] = cv2.GC_PR_FGD
    if not (mask == cv2.GC_BGD).any():
        return comp.copy()
    cv2.setRNGSeed(0)
    bg, fg = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.grabCut(bgr, mask, None, bg, fg, ITERATIONS, cv2.GC_INIT_WITH_MASK)
    return (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
