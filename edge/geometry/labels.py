"""Self-supervised labels from the geometry mode: classes, 255 = ignore, and a confidence.

The labels ``edge-label`` writes for training a network on a robot's own
recordings (the self-supervised loop of the same authors' SSLG work: a
network trained on geometry labels only). A pixel gets the geometry mode's
class (:func:`edge.geometry.segment.segment_geometry`) unless the geometry
is unsure there, where it gets 255 (ignored by the loss, the metrics and
the PR curves):

- **holes**: invalid disparity (nothing was measured);
- **beyond the range**: valid pixels of the road region outside the sure
  range of the anomaly rules (``anomaly_sigmas`` height sigmas above
  ``detect_height``: the sensor cannot tell an obstacle on the road from
  its noise there), or farther than ``max_range`` metres when given. Off
  the road region the range does not matter: an anomaly is on the road by
  definition, so there the geometry's background stands at any range (the
  far backdrop, walls, grass: without it a network never sees far
  background and paints it as anomaly);
- **near a threshold**: drivable pixels within ``margin`` sigmas of the
  ground window's edge (``mask_sigma``); background pixels inside the road
  region (between the drivable area and its convex hull: the road's edge,
  where geometry and colour disagree); pixels within ``border`` pixels of
  the drivable area's boundary.

Anomalies keep their class (their weak rim included: hysteresis already
tied it to strong pixels).

The confidence is ``1 - exp(-m^2 / 2)`` of the margin ``m`` (sigmas) between
a pixel's departure from the road and the threshold that decided its class
(0 at the threshold, 0.39 at 1 sigma, 0.99 at 3): drivable ``m = mask_sigma
- z``, anomaly ``m = z - anomaly_sigmas`` (0 for the weak rim), background
``m = z - mask_sigma`` where it departs from the road, 0.5 where only the
colour split or the region made it background; 0 where ignored.

The **weak labels** (:func:`weak_labels`, ``edge-label``'s ``weak/``) give the
geometry's class back on the pixels the labels ignore for being unsure (beyond
the sure range, near a threshold, beside the drivable boundary): a training
with ``weak_weight`` > 0 learns them at that low weight, so the network is told
something about the far road and the road around each anomaly instead of
nothing (without it, it painted them as anomaly: the precision of
``tools/bench_selfsup.py``'s label model). They stay 255 where nothing was
measured (holes), where the labels speak, and within ``colour_band`` pixels of an
anomaly, where the geometry cannot place the outline (the band of
:mod:`edge.geometry.colour`: half a matching window); there a weak "drivable"
would teach thinner anomalies than the objects.

Tested by ``tests/geometry/test_labels.py``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import numpy as np

__all__ = ["IGNORE", "LabelConfig", "geometry_labels", "weak_labels"]

#: The ignore value of label images (BRIEF §9's void).
IGNORE = 255


@dataclasses.dataclass(frozen=True)
class LabelConfig:
    """How unsure geometry becomes 255 (``edge-label --margin/--border/--max-range``).

    Attributes:
        margin: drivable pixels within this many sigmas of the ground
            window's edge are ignored.
        border: pixels within this many pixels of the drivable boundary are ignored.
        max_range: pixels farther than this are ignored, metres (None: the sure range only).
    """

    margin: float = 1.0
    border: int = 2
    max_range: float | None = None

    def __post_init__(self) -> None:
        from edge.errors import ConfigError

        if not self.margin >= 0:
            raise ConfigError(f"margin={self.margin} must be >= 0 sigmas, e.g. 1")
        if self.border < 0:
            raise ConfigError(f"border={self.border} must be >= 0 pixels, e.g. 2")
        if self.max_range is not None and not self.max_range > 0:
            raise ConfigError(f"max_range={self.max_range} must be > 0 metres, e.g. 8")


def _conf(margin: np.ndarray) -> np.ndarray:
    m = np.maximum(margin, 0.0)
    return 1.0 - np.exp(-0.5 * m * m)


def geometry_labels(result: Any, geometry_config: Any, config: LabelConfig | None = None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Labels and confidence of one frame from its geometry-mode result.

    Args:
        result: the frame's :class:`edge.geometry.segment.GeometryResult`.
        geometry_config: the :class:`edge.geometry.segment.GeometryConfig` it ran with.
        config: :class:`LabelConfig` (defaults when None).

    Returns:
        ``(label, confidence)``: (H, W) uint8 0/1/2/255 and (H, W) uint8
        confidence, 0..255 for 0..1. A result without a road model (a
        degraded frame) is all ignore.
    """
    cfg = config or LabelConfig()
    gcfg = geometry_config
    classes = result.classes
    h, w = classes.shape
    geo = result.geometry
    if geo is None:
        return np.full((h, w), IGNORE, np.uint8), np.zeros((h, w), np.uint8)
    valid = geo.depth > 0
    z = np.abs(geo.residual) / np.maximum(geo.sigma_d, np.float32(1e-6))
    drivable, anomaly = classes == 1, classes == 2
    background = classes == 0
    conf = np.where(drivable, _conf(gcfg.mask_sigma - z), 0.0)
    conf = np.where(anomaly, _conf(z - gcfg.anomaly_sigmas), conf)
    departs = background & valid & (z > gcfg.mask_sigma)
    conf = np.where(departs, _conf(z - gcfg.mask_sigma), conf)
    conf = np.where(background & ~departs, 0.5, conf)
    ignore = ~valid
    ignore |= valid & ~result.sure & ~anomaly & result.region
    if cfg.max_range is not None:
        ignore |= valid & (geo.depth > cfg.max_range)
    ignore |= drivable & (z > gcfg.mask_sigma - cfg.margin)
    ignore |= background & result.region
    if cfg.border > 0:
        kernel = np.ones((2 * cfg.border + 1,) * 2, np.uint8)
        d8 = drivable.view(np.uint8)
        ignore |= (cv2.dilate(d8, kernel) != cv2.erode(d8, kernel)) & ~anomaly
    label = np.where(ignore, IGNORE, classes).astype(np.uint8)
    confidence = np.where(ignore, 0, np.rint(255.0 * conf)).astype(np.uint8)
    return label, confidence


def weak_labels(result: Any, label: np.ndarray, band: int) -> np.ndarray:
    """The geometry's class where the labels abstain, for a low-weight loss.

    Args:
        result: the frame's :class:`edge.geometry.segment.GeometryResult`.
        label: (H, W) uint8 labels of :func:`geometry_labels` for it.
        band: pixels around each geometry anomaly left out (``colour_band``).

    Returns:
        (H, W) uint8: the geometry mode's class 0/1/2 where ``label`` is
        :data:`IGNORE` and the depth is valid, except within ``band`` pixels
        of an anomaly; :data:`IGNORE` elsewhere (all of it without a road model).
    """
    geo = result.geometry
    if geo is None:
        return np.full(label.shape, IGNORE, np.uint8)
    keep = (label == IGNORE) & (geo.depth > 0)
    if band > 0:
        anomaly = (result.classes == 2).view(np.uint8)
        keep &= cv2.dilate(anomaly, np.ones((2 * band + 1,) * 2, np.uint8)) == 0
    return np.where(keep, result.classes, IGNORE).astype(np.uint8)
