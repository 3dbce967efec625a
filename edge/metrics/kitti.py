"""The KITTI road benchmark protocol (BRIEF §6): MaxF and 11-point AP, in perspective
and in bird's-eye view (numpy only).

Protocol (after the KITTI road devkit):

- the road probability map is quantised to 8 bits (the devkit reads 8-bit
  PNGs): level ``q = round(255 p)``; threshold ``k`` (k = 0..255, i.e.
  ``k / 255``) predicts road where ``q >= k``;
- per threshold TP/FP/FN are accumulated over the whole set; precision,
  recall and F = 2PR/(P+R) follow; points with P = R = 0 are dropped;
  **MaxF** is the largest F, **AP** the 11-point VOC average
  (:func:`edge.metrics.curves.voc_ap_11`);
- void ground truth (label 255: black in ``gt_image_2``) is not counted;
- **bird's-eye view**: a road-plane grid of 0.05 m cells, x in [-10, 10] m
  (lateral), z in [6, 46] m (ahead), 400 x 800 cells, row 0 the farthest.
  A road-plane point ``(x, 0, z)`` (road frame, y = 0 on the road) maps to
  the image by ``P2 R0_rect Tr_cam_to_road^-1`` (the devkit's matrix; the
  y column drops out, leaving a 3x3 homography). Each cell takes the value
  of the image pixel nearest to its centre's projection (0-based pixel
  coordinates, pixel centres at integers; the devkit truncates 1-based
  coordinates, a sub-pixel-to-one-pixel shift that samples prediction and
  ground truth identically). Cells that project outside the image are
  not counted. Prediction and ground truth go through the same lookup.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from edge.metrics.confusion import IGNORE_INDEX
from edge.metrics.curves import ScoreHistogram, max_fscore, voc_ap_11

__all__ = ["BEV_RESOLUTION", "BEV_X_RANGE", "BEV_Z_RANGE", "BirdsEyeView",
           "KittiRoadMetrics", "road_scores"]

BEV_RESOLUTION = 0.05            # metres per cell
BEV_X_RANGE = (-10.0, 10.0)      # metres, lateral (road frame x)
BEV_Z_RANGE = (6.0, 46.0)        # metres, ahead (road frame z)
_LEVELS = 256


def _homogeneous(m: np.ndarray, name: str, shape: tuple[int, int]) -> np.ndarray:
    a = np.asarray(m, np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} must be {shape}, got {a.shape}")
    out = np.eye(4)
    out[: shape[0], : shape[1]] = a
    return out


class BirdsEyeView:
    """The KITTI road benchmark's bird's-eye-view grid and its lookup into one image.

    Args:
        P2: (3, 4) projection matrix of the left colour camera (pixels).
        Tr_cam_to_road: (3, 4) rigid transform camera -> road frame (metres;
            road plane y = 0).
        image_shape: (H, W) of the image the maps come from.
        R0_rect: (3, 3) rectifying rotation, or None (identity).
        resolution: cell size, metres.
        x_range, z_range: (min, max) extent of the grid, metres.

    Attributes:
        x: (nx,) cell-centre lateral positions, metres (left to right).
        z: (nz,) cell-centre distances, metres (row 0 = farthest).
        homography: (3, 3) road-plane (x, z, 1) -> homogeneous image (u, v, w).
        u, v: (nz, nx) float64 image coordinates of the cell centres (0-based).
        valid: (nz, nx) bool, cells whose nearest pixel lies inside the image.
    """

    def __init__(self, P2: np.ndarray, Tr_cam_to_road: np.ndarray,
                 image_shape: tuple[int, int], *, R0_rect: np.ndarray | None = None,
                 resolution: float = BEV_RESOLUTION,
                 x_range: tuple[float, float] = BEV_X_RANGE,
                 z_range: tuple[float, float] = BEV_Z_RANGE) -> None:
        if Tr_cam_to_road is None:
            raise ValueError("the bird's-eye view needs Tr_cam_to_road (KITTI road calib)")
        if resolution <= 0 or x_range[1] <= x_range[0] or z_range[1] <= z_range[0]:
            raise ValueError(f"bad BEV grid: resolution {resolution}, x {x_range}, z {z_range}")
        p2 = np.asarray(P2, np.float64)
        if p2.shape != (3, 4):
            raise ValueError(f"P2 must be (3, 4), got {p2.shape}")
        r0 = np.eye(4) if R0_rect is None else _homogeneous(R0_rect, "R0_rect", (3, 3))
        road = _homogeneous(Tr_cam_to_road, "Tr_cam_to_road", (3, 4))
        full = p2 @ r0 @ np.linalg.inv(road)             # road (x, y, z, 1) -> image
        self.homography = full[:, [0, 2, 3]]             # the road plane y = 0
        self.image_shape = (int(image_shape[0]), int(image_shape[1]))
        self.resolution = float(resolution)
        nx = int(round((x_range[1] - x_range[0]) / resolution))
        nz = int(round((z_range[1] - z_range[0]) / resolution))
        self.x = x_range[0] + resolution * (np.arange(nx) + 0.5)
        self.z = z_range[1] - resolution * (np.arange(nz) + 0.5)
        self.x_range, self.z_range = (float(x_range[0]), float(x_range[1])), \
            (float(z_range[0]), float(z_range[1]))
        xx, zz = np.meshgrid(self.x, self.z)
        self.u, self.v, w = self._project(xx, zz)
        h, wdt = self.image_shape
        col = np.floor(self.u + 0.5)
        row = np.floor(self.v + 0.5)
        self.valid = (w > 0) & (col >= 0) & (col < wdt) & (row >= 0) & (row < h)
        self._rows = np.where(self.valid, row, 0).astype(np.intp)
        self._cols = np.where(self.valid, col, 0).astype(np.intp)

    @classmethod
    def from_calib(cls, calib: Any, image_shape: tuple[int, int], **grid: Any) -> BirdsEyeView:
        """From an object with ``P2``, ``Tr_cam_to_road`` and optional ``R0_rect``
        (e.g. ``edge.data.readers.KittiCalib``)."""
        return cls(calib.P2, getattr(calib, "Tr_cam_to_road", None), image_shape,
                   R0_rect=getattr(calib, "R0_rect", None), **grid)

    @property
    def shape(self) -> tuple[int, int]:
        """(nz, nx) cells."""
        return int(self.z.size), int(self.x.size)

    def _project(self, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        hm = self.homography
        uu = hm[0, 0] * x + hm[0, 1] * z + hm[0, 2]
        vv = hm[1, 0] * x + hm[1, 1] * z + hm[1, 2]
        ww = hm[2, 0] * x + hm[2, 1] * z + hm[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            return uu / ww, vv / ww, ww

    def project(self, x: float | np.ndarray, z: float | np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Image coordinates (u column, v row; 0-based, pixels) of road points (x, 0, z)."""
        u, v, _ = self._project(np.asarray(x, np.float64), np.asarray(z, np.float64))
        return u, v

    def cell(self, x: float, z: float) -> tuple[int, int]:
        """(row, col) of the cell holding road point (x, z), metres.

        Raises:
            ValueError: the point is outside the grid.
        """
        col = int(math.floor((x - self.x_range[0]) / self.resolution))
        row = int(math.floor((self.z_range[1] - z) / self.resolution))
        nz, nx = self.shape
        if not (0 <= row < nz and 0 <= col < nx):
            raise ValueError(f"road point x={x} m, z={z} m is outside the BEV grid "
                             f"x {self.x_range}, z {self.z_range}")
        return row, col

    def transform(self, image: np.ndarray, fill: float | int = 0) -> np.ndarray:
        """Resample an (H, W) or (H, W, C) map into the BEV grid (nearest pixel).

        Returns:
            (nz, nx) or (nz, nx, C) array of the image's dtype; ``fill`` in
            cells outside the image.
        """
        img = np.asarray(image)
        if img.shape[:2] != self.image_shape:
            raise ValueError(f"image {img.shape[:2]} does not match the BEV's image shape "
                             f"{self.image_shape}")
        out = img[self._rows, self._cols]
        out[~self.valid] = fill
        return out


def road_scores(hist: ScoreHistogram) -> dict[str, float]:
    """MaxF, 11-point AP and the operating point of a 256-level road histogram.

    Returns:
        ``{"maxf", "ap", "precision", "recall", "threshold"}`` as fractions
        (precision / recall / threshold at MaxF); NaN without road pixels.
    """
    nan = dict.fromkeys(("maxf", "ap", "precision", "recall", "threshold"), math.nan)
    if hist.num_positives == 0:
        return nan
    c = hist.curve().defined()
    keep = ~((c.recall == 0) & (c.precision == 0))
    r, p, t = c.recall[keep], c.precision[keep], c.thresholds[keep]
    f, k = max_fscore(r, p)
    if k < 0:
        return {**nan, "ap": voc_ap_11(r, p)}
    return {"maxf": f, "ap": voc_ap_11(r, p), "precision": float(p[k]),
            "recall": float(r[k]), "threshold": float(t[k])}


class KittiRoadMetrics:
    """Accumulate the KITTI road protocol over a set.

    Args:
        bev: also evaluate in bird's-eye view (needs each frame's calib).
        grid: BEV grid options (``resolution``, ``x_range``, ``z_range``).
    """

    def __init__(self, *, bev: bool = True, **grid: Any) -> None:
        self.bev = bool(bev)
        self.grid = grid
        self.perspective = ScoreHistogram(_LEVELS, threshold_scale=_LEVELS - 1)
        self.birdseye = ScoreHistogram(_LEVELS, threshold_scale=_LEVELS - 1)
        self._bev_cache: dict[bytes, BirdsEyeView] = {}
        self.frames = 0

    @staticmethod
    def levels(road_prob: np.ndarray) -> np.ndarray:
        """8-bit quantisation of road probabilities: ``round(255 p)`` as int64."""
        p = np.clip(np.asarray(road_prob, np.float64), 0.0, 1.0)
        return np.floor(p * (_LEVELS - 1) + 0.5).astype(np.int64)

    def _view(self, calib: Any, shape: tuple[int, int]) -> BirdsEyeView:
        parts = [np.asarray(calib.P2, np.float64), np.asarray(calib.Tr_cam_to_road, np.float64)]
        if getattr(calib, "R0_rect", None) is not None:
            parts.append(np.asarray(calib.R0_rect, np.float64))
        key = b"".join(a.tobytes() for a in parts) + np.asarray(shape).tobytes()
        view = self._bev_cache.get(key)
        if view is None:
            if len(self._bev_cache) > 64:
                self._bev_cache.clear()
            view = self._bev_cache[key] = BirdsEyeView.from_calib(calib, shape, **self.grid)
        return view

    def update(self, road_prob: np.ndarray, label: np.ndarray, calib: Any = None) -> None:
        """Add one frame at the ground truth's resolution.

        Args:
            road_prob: (H, W) float road probability in [0, 1].
            label: (H, W) uint8: 1 road, 0 not road, 255 void.
            calib: the frame's calibration (``P2``, ``Tr_cam_to_road``,
                ``R0_rect``); required when ``bev``.

        Raises:
            ValueError: shapes differ, or ``bev`` without a usable calib.
        """
        lab = np.asarray(label)
        lev = self.levels(road_prob)
        if lev.shape != lab.shape or lab.ndim != 2:
            raise ValueError(f"road_prob {lev.shape} and label {lab.shape} must be equal (H, W)")
        self.perspective.update_levels(lev, lab == 1, lab != IGNORE_INDEX)
        if self.bev:
            if calib is None or getattr(calib, "Tr_cam_to_road", None) is None:
                raise ValueError("bird's-eye-view evaluation needs the frame's calib with "
                                 "Tr_cam_to_road")
            view = self._view(calib, lab.shape)
            lev_b = view.transform(lev, fill=0)
            lab_b = view.transform(lab, fill=IGNORE_INDEX)
            self.birdseye.update_levels(lev_b, lab_b == 1, lab_b != IGNORE_INDEX)
        self.frames += 1

    def result(self) -> dict[str, dict[str, float]]:
        """``{"perspective": road_scores, "bev": road_scores}`` (fractions; bev only if on)."""
        out = {"perspective": road_scores(self.perspective)}
        if self.bev:
            out["bev"] = road_scores(self.birdseye)
        return out
