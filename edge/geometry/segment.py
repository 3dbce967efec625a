"""Geometry-only segmentation: drivable area and road anomalies from the DT, no weights.

The embedded default of ``edge-run`` when no model is given (``mode:
"geometry"`` in every output). Inputs are the left image, the disparity and
the disparity transformation (:func:`kernels.transform_disparity`) of one
frame; everything runs at the source resolution.

The project's reading, step by step:

1. **Ground.** Valid pixels within ``mask_sigma`` noise sigmas of the
   fitted road model ``f(u, v)`` (BRIEF §5), the sigmas of the noise model
   (:mod:`edge.geometry.noise`: the sensor's figure, raised per row band
   where the frame's road scatters more, so a noisy far road stays ground).
   It holds every surface at road level, the road *and* flat off-road
   ground (grass, pavement beside it), which geometry cannot tell apart.
   The feet of walls are removed: a pixel whose upper neighbour keeps its
   disparity (the neighbour is chosen so the road would drop by ``foot_rise``
   pixels, at least 6 noise sigmas: a drop that noise alone does not fake).
2. **Appearance split** (``appearance``, default on). The patch just ahead
   of the robot (ground pixels in the bottom ``seed_fraction`` of the rows,
   the central half of their columns) seeds a colour model: a 32 x 32
   histogram of its CIE Lab chroma (a, b; lightness is left out so shadows
   do not split the road). Ground pixels whose back-projected chroma
   likelihood (box-filtered) is below ``appearance_threshold`` of the
   seed's mode are dropped, and of the rest only the connected components
   that contain seed pixels are kept: the road the robot stands on, not a
   look-alike patch elsewhere. Without enough seed pixels
   (``min_seed_fraction`` of the frame) the step is skipped.
3. **Drivable area**: the per-row extent of the kept ground (from its
   first to its last pixel in each row with at least ``min_row_pixels``),
   which fills the matcher's holes (invalid disparity) inside the road,
   minus the anomalies of step 5.
4. **Road region** (where an anomaly counts as *on* the road): the convex
   hull of the kept ground, united with its per-row extent. The hull takes
   in obstacles standing on the road even where they cover its edge (a
   curb, a box at the border), which a per-row extent would miss.
5. **Anomalies** in metric terms (:mod:`edge.geometry.anomaly`): height
   above (or depth below) the road plane against the noise model, at any
   range (beyond the sure range, where the sensor cannot resolve
   ``detect_height``, a departing pixel rises by more than that), at least
   ``min_height`` tall, grown by hysteresis, kept when at least
   ``min_area`` cm^2; on sequences, persistence over ``persist_k`` of
   ``persist_n`` frames (the pipeline's, :class:`edge.geometry.anomaly.Persistence`).
6. **Outline by colour** (:mod:`edge.geometry.colour`): each anomaly's
   outline is GrabCut's cut in a band around it (depth edges bleed, colour
   edges are sharp); an anomaly colour does not confirm is dropped unless
   it departs by a median of ``sure_sigmas`` noise sigmas.

A degraded DT (no road plane found, implausible roll) gives an empty
result (all background): geometry without a road model cannot say what is
drivable, and the frame is flagged ``degraded``. A DT that fell back on a
calibrated road model (a rig file's ``road``, ``dt.has_road``) is
segmented like a good one, and the frame is still flagged.

Probabilities in this mode are one-hot class indicators (no learned
confidence), so consumers of :class:`PipelineResult` see the same layout
in both modes.

Tested by ``tests/geometry/test_segment.py``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import cv2
import numpy as np

from edge._kernels import kernels
from edge.errors import ConfigError
from edge.geometry.anomaly import find_anomalies
from edge.geometry.colour import refine_by_colour
from edge.geometry.noise import RoadGeometry, road_geometry, sensor_sigma

__all__ = ["GeometryConfig", "GeometryResult", "noise_sensor", "segment_geometry"]


@dataclasses.dataclass(frozen=True)
class GeometryConfig:
    """Parameters of the geometry-only mode (``--set geometry.<field>=value``).

    How each default was chosen is in :mod:`edge.geometry.noise` (the noise
    figures) and :mod:`edge.geometry.anomaly` (the rules); none was tuned on
    the real GMRP frames.

    Attributes:
        stereo_sigma: disparity noise of the stereo matcher, pixels (SGBM on
            sharp pairs: 0.2-0.3 px road residual, BRIEF §5).
        depth_rms_fraction: a depth camera's RMS depth error as a fraction of
            the range at ``depth_rms_range`` (D415 datasheet: 2 % at 2 m).
        depth_rms_range: that range, metres.
        mask_sigma: ground window around the road model, noise sigmas.
        anomaly_sigmas: strong anomaly pixels depart by more, noise sigmas.
        weak_sigmas: weak pixels (hysteresis) depart by more, noise sigmas.
        anomaly_threshold: strong pixels also depart by more than this,
            disparity pixels (the matcher's integer step).
        weak_threshold: weak pixels also depart by more than this, pixels.
        min_height: strong pixels rise (or sink) at least this much, metres.
        detect_height: the sensor resolves an obstacle this tall, metres, where
            ``anomaly_sigmas`` height sigmas stay under it (the sure range:
            the labels abstain on the road beyond it).
        far_seeds: strong pixels beyond the sure range seed anomalies too
            (they rise by more than ``detect_height``); False: only within it.
        min_area: smallest anomaly, cm^2 of strong pixels.
        on_road: a departing component with less than this fraction of its
            area on the road region is the road's border, not an anomaly.
        persist_k, persist_n: on sequences an anomaly must be seen in
            ``persist_k`` of ``persist_n`` frames (1 of 1: off).
        colour_refine: take each anomaly's outline from the colour image and
            drop the ones colour does not confirm, unless geometrically sure
            (rule 6, :mod:`edge.geometry.colour`).
        sure_sigmas: rule 6 keeps an anomaly colour does not confirm when its
            strong pixels depart by a median of this many noise sigmas.
        colour_band: the least band, pixels, in which rule 6 may move an
            outline (half a 9-pixel matching window).
        appearance: split the ground by the chroma of the patch ahead.
        appearance_threshold: kept ground's chroma likelihood, as a fraction
            of the seed's mode (0..1).
        seed_fraction: bottom fraction of the rows that seeds the colour model.
        min_seed_fraction: the appearance step needs at least this fraction
            of the frame in seed pixels.
        min_row_pixels: a row needs this many ground pixels to get an extent.
        foot_rise: smallest road disparity drop (pixels) over which a ground
            pixel is compared with the pixel above it to find the feet of
            walls (step 1); at least 6 noise sigmas.
    """

    stereo_sigma: float = 0.25
    depth_rms_fraction: float = 0.02
    depth_rms_range: float = 2.0
    mask_sigma: float = 3.0
    anomaly_sigmas: float = 3.0
    weak_sigmas: float = 2.0
    anomaly_threshold: float = 1.0
    weak_threshold: float = 0.5
    min_height: float = 0.02
    detect_height: float = 0.10
    far_seeds: bool = True
    min_area: float = 25.0
    on_road: float = 0.5
    persist_k: int = 1
    persist_n: int = 1
    colour_refine: bool = True
    sure_sigmas: float = 5.0
    colour_band: int = 4
    appearance: bool = True
    appearance_threshold: float = 0.1
    seed_fraction: float = 0.25
    min_seed_fraction: float = 0.002
    min_row_pixels: int = 3
    foot_rise: float = 2.0

    def __post_init__(self) -> None:
        positive = {"stereo_sigma": "pixels, e.g. 0.25", "depth_rms_fraction": "e.g. 0.02",
                    "depth_rms_range": "metres, e.g. 2.0", "mask_sigma": "sigmas, e.g. 3",
                    "anomaly_sigmas": "sigmas, e.g. 3", "weak_sigmas": "sigmas, e.g. 2",
                    "anomaly_threshold": "pixels, e.g. 1.0", "detect_height": "metres, e.g. 0.1",
                    "foot_rise": "pixels, e.g. 2.0"}
        for name, hint in positive.items():
            if not getattr(self, name) > 0:
                raise ConfigError(f"geometry.{name}={getattr(self, name)} must be > 0 ({hint})")
        if not 0 < self.weak_threshold <= self.anomaly_threshold:
            raise ConfigError(f"geometry.weak_threshold={self.weak_threshold} must be in "
                              f"(0, anomaly_threshold={self.anomaly_threshold}] pixels")
        if not self.weak_sigmas <= self.anomaly_sigmas:
            raise ConfigError(f"geometry.weak_sigmas={self.weak_sigmas} must be <= "
                              f"anomaly_sigmas={self.anomaly_sigmas}")
        for name in ("min_height", "min_area"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"geometry.{name}={getattr(self, name)} must be >= 0")
        if not 1 <= self.persist_k <= self.persist_n:
            raise ConfigError(f"geometry.persist_k={self.persist_k}, persist_n="
                              f"{self.persist_n}: need 1 <= persist_k <= persist_n, e.g. 2 of 3")
        for name in ("appearance_threshold", "seed_fraction", "min_seed_fraction", "on_road"):
            value = getattr(self, name)
            if not 0 <= value < 1:
                raise ConfigError(f"geometry.{name}={value} must be in [0, 1)")
        if not self.sure_sigmas >= self.anomaly_sigmas:
            raise ConfigError(f"geometry.sure_sigmas={self.sure_sigmas} must be >= "
                              f"anomaly_sigmas={self.anomaly_sigmas}")
        if self.colour_band < 1:
            raise ConfigError(f"geometry.colour_band={self.colour_band} must be >= 1 pixel")
        if self.min_row_pixels < 1:
            raise ConfigError(f"geometry.min_row_pixels={self.min_row_pixels} must be >= 1")


@dataclasses.dataclass
class GeometryResult:
    """What the geometry-only mode found in one frame.

    Attributes:
        classes: (H, W) uint8, 0 background, 1 drivable area, 2 road anomaly.
        ground: (H, W) bool, the kept road-level ground (after step 2).
        region: (H, W) bool, the road region of step 4.
        deviation: (H, W) float32 ``|T-Disp - delta|`` pixels, 0 on invalid pixels.
        appearance_used: whether the appearance split ran.
        geometry: the frame's :class:`edge.geometry.noise.RoadGeometry`, or
            None without a road model.
        strong: (H, W) bool, the strong anomaly pixels (step 5).
        sure: (H, W) bool, pixels within the sure range (step 5).
    """

    classes: np.ndarray
    ground: np.ndarray
    region: np.ndarray
    deviation: np.ndarray
    appearance_used: bool
    geometry: RoadGeometry | None = None
    strong: np.ndarray | None = None
    sure: np.ndarray | None = None


def _row_extent(mask: np.ndarray, min_pixels: int) -> np.ndarray:
    """(H, W) bool: each row with >= ``min_pixels`` filled from its first to its last pixel."""
    h, w = mask.shape
    rows = mask.sum(axis=1) >= min_pixels
    first = np.argmax(mask, axis=1)
    last = w - 1 - np.argmax(mask[:, ::-1], axis=1)
    cols = np.arange(w)
    return rows[:, None] & (cols[None, :] >= first[:, None]) & (cols[None, :] <= last[:, None])


def _vertical_feet(disparity: np.ndarray, valid: np.ndarray, pv: float,
                   rise: float) -> np.ndarray:
    """(H, W) bool: pixels with a vertical surface above them (step 1).

    On the road, the pixel ``k`` rows up lies farther away, its disparity
    about ``pv k`` lower (``pv`` the road model's disparity slope per row);
    on a vertical surface it keeps the disparity. ``k`` is chosen so the
    road drop is ``rise`` pixels; a pixel whose upper neighbour's disparity
    lies above the midpoint (``d - rise / 2``) stands at the foot of a wall
    or an obstacle rather than on the road.
    """
    h = disparity.shape[0]
    if pv <= 0:
        return np.zeros(disparity.shape, bool)
    k = int(min(max(2, np.ceil(rise / pv)), max(2, h // 8)))
    out = np.zeros(disparity.shape, bool)
    up, up_ok = disparity[:-k], valid[:-k]
    here = disparity[k:]
    out[k:] = valid[k:] & up_ok & (up > here - np.float32(0.5 * pv * k))
    return out


def _convex_hull(mask: np.ndarray) -> np.ndarray:
    """(H, W) bool: the filled convex hull of ``mask``'s pixels ((H, W) bool).

    The hull of a pixel set is the hull of each row's leftmost and rightmost
    pixel (every other pixel of a row lies on the segment between them), so
    it is built from at most 2 H points instead of every pixel: 26 -> 1 ms on
    a 1280 x 720 GMRP frame, the same polygon.
    """
    rows = np.flatnonzero(mask.any(axis=1))
    out = np.zeros(mask.shape, np.uint8)
    if rows.size == 0:
        return out.view(bool)
    inside = mask[rows]
    left = inside.argmax(axis=1)
    right = mask.shape[1] - 1 - inside[:, ::-1].argmax(axis=1)
    points = np.concatenate([np.stack([left, rows], 1), np.stack([right, rows], 1)])
    if int(inside.sum()) >= 3:
        cv2.fillConvexPoly(out, cv2.convexHull(points.astype(np.int32)), 1)
    return out.view(bool)


def _odd(n: float) -> int:
    k = max(3, int(round(n)))
    return k if k % 2 else k + 1


def _appearance_split(rgb: np.ndarray, ground: np.ndarray, cfg: GeometryConfig
                      ) -> np.ndarray | None:
    """Step 2: ground pixels coloured like the seed patch, in seeded components (or None)."""
    h, w = ground.shape
    seed = ground.copy()
    seed[: int(h * (1.0 - cfg.seed_fraction))] = False
    cols = np.flatnonzero(seed.any(axis=0))
    if cols.size == 0:
        return None
    c0, c1 = np.percentile(cols, [25, 75]).astype(int)
    seed[:, :c0] = False
    seed[:, c1 + 1:] = False
    if seed.sum() < max(16, cfg.min_seed_fraction * h * w):
        return None
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2Lab)
    hist = cv2.calcHist([lab], [1, 2], seed.view(np.uint8), [32, 32], [0, 256, 0, 256])
    hist *= 255.0 / max(float(hist.max()), 1.0)
    like = cv2.calcBackProject([lab], [1, 2], hist, [0, 256, 0, 256], 1)
    k = _odd(w / 64)
    like = cv2.blur(like, (k, k))
    keep = ground & (like >= cfg.appearance_threshold * 255.0)
    closed = cv2.morphologyEx(keep.view(np.uint8), cv2.MORPH_CLOSE,
                              np.ones((k, k), np.uint8))
    n, labels = cv2.connectedComponents(closed)
    seeded = np.zeros(n, bool)
    seeded[np.unique(labels[seed & keep])] = True
    seeded[0] = False
    if not seeded.any():
        return None
    kept = keep & seeded[labels]
    # thin horizontal slivers (far ground at the horizon) would stretch the per-row extent
    vertical = np.ones((k, 1), np.uint8)
    return cv2.morphologyEx(kept.view(np.uint8), cv2.MORPH_OPEN, vertical).view(bool)


def noise_sensor(frame: Any, choice: str = "auto") -> str:
    """The noise model of a frame's disparity: ``"rgbd"`` when it comes from the frame's
    depth (``choice`` as :func:`edge.geometry.disparity.frame_disparity` takes it),
    ``"stereo"`` otherwise (matched, or given as a disparity)."""
    if choice != "stereo" and frame.depth is not None:
        return "rgbd"
    return "stereo"


def _fallback_intrinsics(width: int, height: int) -> Any:
    """fx = fy = 0.75 width, centred, 0.12 m: the pipeline's uncalibrated camera model."""
    return kernels.Intrinsics(0.75 * width, 0.75 * width, (width - 1) / 2.0,
                              (height - 1) / 2.0, 0.12)


def segment_geometry(rgb: np.ndarray, disparity: np.ndarray, dt: Any,
                     config: GeometryConfig | None = None, *, intrinsics: Any = None,
                     sensor: str = "stereo") -> GeometryResult:
    """Classes of one frame from geometry (and the road's colour), no trained weights.

    Args:
        rgb: (H, W, 3) uint8 RGB left image.
        disparity: (H, W) float32 disparity, pixels; 0 = invalid.
        dt: the frame's ``kernels.DTResult`` (T-Disp, road mask, delta, status).
        config: :class:`GeometryConfig` (defaults when None).
        intrinsics: ``kernels.Intrinsics`` of the frame (metric heights and
            areas); None = the uncalibrated model (fx = 0.75 W, B = 0.12 m).
        sensor: the noise model, ``"stereo"`` (a matcher's disparity) or
            ``"rgbd"`` (a depth camera's depth), :data:`edge.geometry.noise.SENSORS`.

    Returns:
        :class:`GeometryResult`; all background when the DT has no road model
        (degraded without a calibrated fallback: ``not dt.has_road``).
    """
    cfg = config or GeometryConfig()
    h, w = disparity.shape
    valid = disparity > 0
    deviation = np.where(valid, np.abs(dt.tdisp - np.float32(dt.delta)),
                         np.float32(0)).astype(np.float32)
    empty = np.zeros((h, w), bool)
    if not dt.has_road:
        return GeometryResult(np.zeros((h, w), np.uint8), empty, empty, deviation, False)
    intr = intrinsics if intrinsics is not None else _fallback_intrinsics(w, h)
    floor = sensor_sigma(sensor, intr, stereo_sigma=cfg.stereo_sigma,
                         depth_rms_fraction=cfg.depth_rms_fraction,
                         depth_rms_range=cfg.depth_rms_range)
    geo = road_geometry(disparity, dt, intr, floor)
    road = valid & (np.abs(geo.residual) < cfg.mask_sigma * geo.sigma_d)
    rise = max(cfg.foot_rise, 6.0 * floor)
    ground = road & ~_vertical_feet(disparity, valid, dt.plane[2], rise)
    split = _appearance_split(rgb, ground, cfg) if cfg.appearance else None
    if split is not None:
        ground = split
    extent = _row_extent(ground, cfg.min_row_pixels)
    region = _convex_hull(ground) | extent
    # a match that lies left of the right image's first column cannot be right
    inside = disparity <= np.arange(w, dtype=np.float32)[None, :]
    masks = find_anomalies(geo, valid, region, road, inside, cfg)
    anomaly = masks.anomaly
    if cfg.colour_refine and anomaly.any():
        anomaly = refine_by_colour(rgb, anomaly, masks.strong, geo, cfg)
    classes = np.zeros((h, w), np.uint8)
    classes[extent] = 1
    classes[anomaly] = 2
    return GeometryResult(classes, ground, region, deviation, split is not None, geo,
                          masks.strong, masks.sure)
