"""Road anomalies in metric terms: the rules of the geometry mode, each on a stated fact.

Inputs are a frame's :class:`edge.geometry.noise.RoadGeometry` (height above
the fitted road plane, its noise sigma, depth, pixel footprints) and the
road region of :mod:`edge.geometry.segment`. The rules, in order:

1. **Sure range.** Where ``anomaly_sigmas`` height sigmas are at most
   ``detect_height`` (metres) the sensor resolves an obstacle of that height
   (a curb stone, 10 cm by default) from its own noise; beyond it, it cannot.
   ``sigma_h`` grows with Z (with Z^2 in depth), so this is a range limit per
   sensor and per frame (GMRP's D415: about 9 m on a good road, 4-5 m on its
   reflective corridor floor). The range limits what the geometry may call
   free road (the labels of :mod:`edge.geometry.labels` abstain on the road
   beyond it), not what it may call an obstacle: a pixel beyond it that
   departs by ``anomaly_sigmas`` rises by more than ``detect_height`` and is
   no likelier to be noise than a near one, so it seeds an anomaly too
   (``far_seeds``; off, only pixels within the range seed, the rule before
   2026-12-24). Noise that fakes a blob far away, where a pixel's footprint
   is large and ``min_area`` passes with a few pixels, is rule 6's to drop
   (:mod:`edge.geometry.colour`: unless colour confirms it or it departs by
   ``sure_sigmas``). Measured, off -> on: the rendered drives of
   ``tools/bench_selfsup.py`` (48 held-out frames) anomaly IoU 0.594 ->
   0.686 at precision 0.915 -> 0.921, 40 held-out rendered seeds 0.629 ->
   0.661 at 0.908 -> 0.898; the two GMRP frames unchanged.
2. **Strong pixels**: valid pixels of the region, inside the right image's
   field of view (and within the sure range without ``far_seeds``), whose
   height departs from the plane by more than ``anomaly_sigmas`` noise
   sigmas (3: a false-alarm rate of 0.27 % per pixel for Gaussian noise), by
   more than ``anomaly_threshold`` disparity pixels
   (the matcher's integer step) and by at least ``min_height`` metres (2 cm:
   above the 13 mm level change a wheelchair route may have, with a bevel,
   under the ADA standard's 303.3).
   A departing component that lies mostly beside the road region (less
   than ``on_road``, 0.5, of its area in the rows the region spans lies on
   it) is the road's border (a wall, a hedge, the kerb down to the
   street), not an object on the road.
3. **Hysteresis.** Weak pixels (valid ones departing to the same side, up
   or down, by more than ``weak_sigmas`` sigmas and ``weak_threshold``
   pixels, and the invalid pixels of the region off the road: the
   matcher's holes around an obstacle) join an anomaly only when connected
   to strong pixels, within as many pixels of them as the obstacle's
   disparity step over the road (the width of a stereo sensor's occlusion
   hole beside it). The growth stops there, so weak noise does not chain a
   small obstacle to a large noisy patch, nor an obstacle to its mirror
   image in a shiny floor (which lies below the plane).
4. **Physical size.** A connected component is an anomaly when its strong
   pixels cover at least ``min_area`` cm^2 (each pixel's footprint from its
   depth and the intrinsics): correlated depth noise makes blobs of many
   pixels far away, a few cm^2 in all; a 5 cm x 5 cm stone face is 25 cm^2.
5. **Persistence** (sequences, :class:`Persistence`): an anomaly is reported
   when it overlaps anomalies of at least ``k - 1`` of the ``n - 1`` frames
   before it (``persist_k`` of ``persist_n``; off at k = 1). Noise blobs
   flicker from frame to frame; obstacles stay. The pipeline marks an
   unconfirmed one background (not drivable either).

Rule 6, the outline from the colour image, is :mod:`edge.geometry.colour`.

Tested by ``tests/geometry/test_anomaly.py``.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Any

import cv2
import numpy as np

__all__ = ["AnomalyMasks", "Persistence", "find_anomalies"]


@dataclasses.dataclass
class AnomalyMasks:
    """The anomaly rules' masks of one frame (all (H, W) bool).

    Attributes:
        anomaly: the kept anomalies (rules 1-4).
        strong: the strong pixels (rule 2).
        sure: pixels where the sensor resolves ``detect_height`` (rule 1).
    """

    anomaly: np.ndarray
    strong: np.ndarray
    sure: np.ndarray


def find_anomalies(geo: Any, valid: np.ndarray, region: np.ndarray, road: np.ndarray,
                   inside: np.ndarray, cfg: Any) -> AnomalyMasks:
    """Rules 1-4 on one frame.

    Args:
        geo: the frame's :class:`edge.geometry.noise.RoadGeometry`.
        valid: (H, W) bool, valid disparity.
        region: (H, W) bool, where an anomaly counts as on the road.
        road: (H, W) bool, pixels at road level (the ground window).
        inside: (H, W) bool, matches inside the right image's field of view.
        cfg: the :class:`edge.geometry.segment.GeometryConfig`.
    """
    h, w = valid.shape
    z = np.abs(geo.residual) / np.maximum(geo.sigma_d, np.float32(1e-6))
    dev = np.abs(geo.residual)
    sure = valid & (cfg.anomaly_sigmas * geo.sigma_h <= cfg.detect_height)
    seedable = valid & inside if cfg.far_seeds else valid & inside & sure
    rising = (seedable & (z > cfg.anomaly_sigmas) & (dev > cfg.anomaly_threshold)
              & (np.abs(geo.height) >= cfg.min_height))
    strong = region & rising & ~_border(rising, region, geo, cfg.on_road)
    departs = valid & (z > cfg.weak_sigmas) & (dev > cfg.weak_threshold)
    holes = region & ~valid & ~road
    anomaly = np.zeros((h, w), bool)
    for side in (geo.residual > 0, geo.residual < 0):     # rising obstacles, sinking holes
        seeds = strong & side
        grown = _grow(seeds, region & ((departs & side) | holes), geo)
        n, labels = cv2.connectedComponents(grown.view(np.uint8))
        area = np.bincount(labels[seeds], weights=geo.area[seeds], minlength=n)
        keep = area >= max(cfg.min_area, 1e-9)
        keep[0] = False
        anomaly |= keep[labels]
    return AnomalyMasks(anomaly, strong, sure)


def _border(rising: np.ndarray, region: np.ndarray, geo: Any, on_road: float) -> np.ndarray:
    """(H, W) bool: departing components lying mostly (by area) outside the region.

    Such a component is the road's border (a wall, a hedge, a kerb down to
    the street), not an object on the road: less than ``on_road`` of its
    area in the rows the region spans lies on the region.
    """
    out = np.zeros(rising.shape, bool)
    # only the rows the road region spans count: an obstacle taller than the camera rises
    # above the horizon, out of the region, and is still on the road
    rows = region.any(axis=1)[:, None]
    for side in (geo.residual > 0, geo.residual < 0):
        part = rising & side
        n, labels = cv2.connectedComponents(part.view(np.uint8))
        level = part & rows
        total = np.bincount(labels[level], weights=geo.area[level], minlength=n)
        inner = np.bincount(labels[part & region], weights=geo.area[part & region],
                            minlength=n)
        drop = inner < on_road * total
        drop[0] = False
        out |= drop[labels]
    return out


def _grow(strong: np.ndarray, weak: np.ndarray, geo: Any) -> np.ndarray:
    """Strong pixels grown through weak ones (geodesic dilation, 3 x 3 steps).

    The step count is the strong pixels' disparity step over the road (90th
    percentile of ``|d - d_r|``, pixels, 1 to 64): a stereo sensor's
    occlusion hole beside an obstacle is as wide as that step, and the
    weak rim of an obstacle lies within it.
    """
    if not strong.any():
        return strong
    step = float(np.percentile(np.abs(geo.residual[strong]), 90))
    steps = int(min(64, max(1, np.ceil(step))))
    allowed = (strong | weak).view(np.uint8)
    out = strong.view(np.uint8).copy()
    kernel = np.ones((3, 3), np.uint8)
    for _ in range(steps):
        nxt = cv2.dilate(out, kernel) & allowed
        if np.array_equal(nxt, out):
            break
        out = nxt
    return out.view(bool)


class Persistence:
    """Rule 5: an anomaly must overlap anomalies of ``k - 1`` of the ``n - 1`` frames before.

    Args:
        k, n: the counts (1 <= k <= n); k = 1 keeps everything.
        radius: the earlier masks are dilated by this many pixels (the robot
            moves between frames).

    Call :meth:`update` once per frame, in order; it returns the persistent
    part of the frame's anomaly mask. Frames of another size restart it.
    """

    def __init__(self, k: int, n: int, radius: int = 5) -> None:
        if not 1 <= k <= n:
            raise ValueError(f"persistence k={k}, n={n}: need 1 <= k <= n")
        self.k, self.n, self.radius = int(k), int(n), int(radius)
        self._history: collections.deque[np.ndarray] = collections.deque(maxlen=max(1, n - 1))

    def update(self, anomaly: np.ndarray) -> np.ndarray:
        """(H, W) bool -> (H, W) bool, the components seen often enough."""
        if self._history and self._history[0].shape != anomaly.shape:
            self._history.clear()
        out = anomaly
        if self.k > 1:
            n, labels = cv2.connectedComponents(anomaly.view(np.uint8))
            seen = np.zeros(n, np.int64)
            for past in self._history:
                hit = np.zeros(n, bool)
                hit[np.unique(labels[past & anomaly])] = True
                seen += hit
            keep = seen >= self.k - 1
            keep[0] = False
            out = keep[labels]
        if self.n > 1:
            kernel = np.ones((2 * self.radius + 1,) * 2, np.uint8)
            self._history.append(cv2.dilate(anomaly.view(np.uint8), kernel).view(bool))
        return out
