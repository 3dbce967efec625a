"""The second input modalities of BRIEF §9, computed from disparity and intrinsics.

Every modality is a float32 ``(c, H, W)`` array at the input resolution;
invalid pixels (disparity 0, NaN, inf, negative) are 0 in every channel.

| name | c | content | unit / range |
|---|---|---|---|
| ``tdisp`` | 1 | transformed disparity (kernels.transform) | px; road ~ delta, >= epsilon |
| ``disparity`` | 1 | the disparity itself | px, > 0 |
| ``normal`` | 3 | unit surface normal (x right, y down, z forward), facing the camera | [-1, 1] |
| ``elevation`` | 1 | signed height above the fitted ground plane | m; > 0 above, < 0 below |
| ``hha`` | 3 | disparity, height above ground, angle of normal to up | px, m, rad [0, pi] |

Interpretations:

- **Normals (SNE of SNE-RoadSeg, Fan et al. ECCV 2020).** With inverse depth
  ``rho = 1/Z = d / (fx B)``: ``nx = fx d(rho)/du``, ``ny = fy d(rho)/dv``
  (central differences, one-sided next to invalid pixels or the border).
  For each of the 8 neighbours ``j`` with valid depth, the plane through
  the pixel gives ``nz_j = -(nx dX_j + ny dY_j) / dZ_j``; the unit vectors
  ``(nx, ny, nz_j)`` are summed and the sum normalised (this keeps the
  azimuth of ``(nx, ny)`` exactly, as SNE's angle form does). The common
  factor ``1 / (fx B)`` cancels, so normals need no baseline. A pixel with
  zero inverse-depth gradient is fronto-parallel: ``(0, 0, -1)``. Normals
  are oriented towards the camera (``n . ray <= 0``). Computed in float32
  with every step to a neighbour scaled by ``d d_j > 0`` (which leaves each
  candidate unchanged): the depth step becomes ``d - d_j``, exact in
  float32, so nothing cancels (``kernels/modalities_cpu.py``).
- **Elevation.** The DT road model is a disparity plane
  ``d = p0 + pu u + pv v``; it is the 3-D plane ``n . P = h`` with
  ``n = m / |m|``, ``m = (pu, pv fy / fx, (p0 + pu cx + pv cy) / fx)`` and
  camera height ``h = B / |m|``. A pixel's height above it is then
  ``h (d - f(u, v)) / d`` metres (exact, no depth division needed).
- **HHA** (Gupta et al. 2014): channel 1 the disparity, channel 2 the
  elevation above, channel 3 ``acos(n . up)`` with ``up = -m / |m|`` the
  fitted ground's upward normal (0 on the road, pi/2 on walls), in physical
  units rather than the original 8-bit encoding. ``acos`` is evaluated by
  Abramowitz & Stegun 4.4.46 (a polynomial, |error| <= 2e-8 rad, below
  float32's resolution) so the one-pass kernel vectorises.
- The fitted ground comes from :func:`kernels.transform_disparity`
  (roll fitted, or given in fixed-rig mode), so every modality is computed
  with the same road model the pipeline reports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kernels import jit as _jit
from kernels.camera import Intrinsics
from kernels.modalities_cpu import _elevation, _hha, _normals, _reciprocal_scaled, _sanitize
from kernels.transform.driver import _check_disparity, _is_device_array, transform_disparity
from kernels.transform.options import DTOptions, DTResult

__all__ = [
    "MODALITY_CHANNELS",
    "MODALITY_DEFAULT_NORM",
    "ModalityResult",
    "coefficient_of_variation",
    "compute_modality",
    "depth_to_disparity",
    "disparity_to_depth",
    "elevation",
    "ground_plane",
    "hha",
    "surface_normals",
]

MODALITY_CHANNELS: dict[str, int] = {
    "tdisp": 1,
    "disparity": 1,
    "normal": 3,
    "elevation": 1,
    "hha": 3,
}

# Per-channel (mean, std) over all pixels (invalid zeros included, as the network sees
# them) of 50 default synthetic scenes (SceneConfig(), 320x480, seeds 0-49) and the two
# real GMRP frames (cropped 690x920), every frame weighted equally, with the default
# DTOptions; reproduce with `python tools/modality_stats.py`. Models store their own
# values in their metadata; these are the defaults for new configs.
MODALITY_DEFAULT_NORM: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "tdisp": ((28.8,), (16.6,)),
    "disparity": ((10.4,), (11.6,)),
    "normal": ((-0.00405, -0.0472, -0.0245), (0.585, 0.62, 0.257)),
    "elevation": ((0.727,), (1.18,)),
    "hha": ((10.4, 0.727, 1.19), (11.6, 1.18, 0.975)),
}


@dataclass(frozen=True)
class ModalityResult:
    """A modality and the DT it was computed with.

    Attributes:
        name: modality name (a key of ``MODALITY_CHANNELS``).
        data: (c, H, W) float32, units per the module table; 0 on invalid pixels.
        dt: the :class:`kernels.DTResult` (roll, road mask, status) used.
    """

    name: str
    data: np.ndarray
    dt: DTResult


# ----------------------------------------------------------------------------- public API


def _check_intrinsics(intrinsics: Any) -> Intrinsics:
    if not isinstance(intrinsics, Intrinsics):
        raise TypeError(
            f"intrinsics must be kernels.Intrinsics, got {type(intrinsics).__name__}"
        )
    return intrinsics


def _check_depth(depth: Any) -> np.ndarray:
    if not isinstance(depth, np.ndarray) or depth.ndim != 2:
        raise ValueError(f"depth must be a 2-D (H, W) float32 array of metres, got "
                         f"{getattr(depth, 'shape', type(depth).__name__)}")
    if depth.dtype == np.float32:
        return np.ascontiguousarray(depth)
    if depth.dtype in (np.float64, np.float16):
        return np.ascontiguousarray(depth, dtype=np.float32)
    raise TypeError(f"depth dtype {depth.dtype} is not floating; pass float32 metres "
                    "(e.g. uint16 millimetres: z.astype(np.float32) / 1000)")


def depth_to_disparity(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Disparity from depth, ``d = fx B / Z``.

    Args:
        depth: (H, W) float32 depth along the optical axis, metres; 0, NaN,
            inf and negative are invalid.
        intrinsics: fx (pixels) and baseline (metres) are used.

    Returns:
        (H, W) float32 disparity, pixels; 0 where the depth is invalid.
    """
    intr = _check_intrinsics(intrinsics)
    return _reciprocal_scaled(_check_depth(depth), intr.focal_baseline)


def disparity_to_depth(disparity: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Depth from disparity, ``Z = fx B / d``.

    Args:
        disparity: (H, W) float32 disparity, pixels; 0, NaN, inf and negative are invalid.
        intrinsics: fx (pixels) and baseline (metres) are used.

    Returns:
        (H, W) float32 depth, metres; 0 where the disparity is invalid.
    """
    intr = _check_intrinsics(intrinsics)
    return _reciprocal_scaled(_check_disparity(disparity), intr.focal_baseline)


def surface_normals(disparity: np.ndarray, intrinsics: Intrinsics, *,
                    device: str = "auto", output: str = "host") -> np.ndarray:
    """SNE surface normals (module docstring) from disparity.

    Args:
        disparity: (H, W) float32, pixels; 0/NaN/inf/negative invalid.
        intrinsics: camera intrinsics (the baseline is not needed).
        device: ``"auto" | "cpu" | "cuda"``.
        output: ``"host"``, or ``"device"`` (CUDA only): the normals stay on the
            GPU as a device array (CUDA array interface). With ``device="cuda"``
            the disparity may be a float32 device array too (no upload).

    Returns:
        (3, H, W) float32 unit normals (x right, y down, z forward) facing
        the camera; (0, 0, 0) on invalid pixels and where no neighbour helps.
    """
    intr = _check_intrinsics(intrinsics)
    if output not in ("host", "device"):
        raise ValueError(f"output={output!r} must be 'host' or 'device'")
    if _jit.resolve_device(device) == "cuda":
        from kernels.transform import cuda

        disp = disparity if _is_device_array(disparity) else _check_disparity(disparity)
        return cuda.normals(disp, intr.fx, intr.fy, intr.cx, intr.cy, host=output == "host")
    if output == "device":
        raise ValueError("output='device' needs device='cuda' (the CPU result is on the host)")
    disp = _check_disparity(disparity)
    return _normals(disp, intr.fx, intr.fy, intr.cx, intr.cy)


def ground_plane(dt: DTResult, intrinsics: Intrinsics) -> tuple[np.ndarray, float]:
    """The 3-D ground plane of a DT road model.

    Args:
        dt: result of :func:`kernels.transform_disparity`.
        intrinsics: camera intrinsics.

    Returns:
        ``up`` (3,) float64 unit upward normal in camera coordinates (x
        right, y down, z forward) and the camera height above the plane,
        metres. A model without any disparity (all-invalid frame) returns
        ``(0, -1, 0)`` and NaN.
    """
    intr = _check_intrinsics(intrinsics)
    p0, pu, pv = dt.plane
    m = np.array([pu, pv * intr.fy / intr.fx, (p0 + pu * intr.cx + pv * intr.cy) / intr.fx])
    norm = float(np.linalg.norm(m))
    if not norm > 0:
        return np.array([0.0, -1.0, 0.0]), math.nan
    return -m / norm, intr.baseline / norm


def elevation(disparity: np.ndarray, intrinsics: Intrinsics, dt: DTResult) -> np.ndarray:
    """Height above the DT's ground plane.

    Args:
        disparity: (H, W) float32, pixels (0/NaN/inf/negative invalid).
        intrinsics: camera intrinsics; baseline in metres.
        dt: the DT of this disparity (its road model is the ground).

    Returns:
        (H, W) float32 metres: > 0 above the ground, < 0 below (potholes);
        0 on invalid pixels or when the DT has no plane.
    """
    disp = _check_disparity(disparity)
    _, cam_h = ground_plane(dt, intrinsics)
    if not math.isfinite(cam_h):
        return np.zeros(disp.shape, np.float32)
    p0, pu, pv = dt.plane
    return _elevation(disp, p0, pu, pv, cam_h)


def hha(disparity: np.ndarray, intrinsics: Intrinsics, dt: DTResult, *,
        normals: np.ndarray | None = None, device: str = "auto") -> np.ndarray:
    """HHA encoding in physical units (module docstring).

    Args:
        disparity: (H, W) float32, pixels.
        intrinsics: camera intrinsics.
        dt: the DT of this disparity.
        normals: precomputed (3, H, W) normals, or None to compute them.
        device: for the normals.

    Returns:
        (3, H, W) float32: disparity (px), height above ground (m), angle
        between the normal and the ground's up direction (rad, [0, pi]).

    Raises:
        ValueError: ``normals`` is not (3, H, W) of the disparity's size.
    """
    disp = _check_disparity(disparity)
    if normals is None:
        normals = surface_normals(disp, intrinsics, device=device)
    normals = np.asarray(normals)
    if normals.shape != (3,) + disp.shape:
        raise ValueError(f"normals must be (3, H, W) = {(3,) + disp.shape}, got {normals.shape}")
    up, cam_h = ground_plane(dt, intrinsics)
    p0, pu, pv = dt.plane
    return _hha(disp, np.ascontiguousarray(normals, dtype=np.float32), p0, pu, pv,
                cam_h if math.isfinite(cam_h) else 0.0, float(up[0]), float(up[1]),
                float(up[2]))


def compute_modality(name: str, disparity: np.ndarray, intrinsics: Intrinsics, *,
                     roll: float | None = None, options: DTOptions | None = None,
                     device: str = "auto", dt: DTResult | None = None,
                     road: tuple[float, float] | None = None) -> ModalityResult:
    """Any second modality of BRIEF §9 by name, with the DT it used.

    The DT is always run (or taken from ``dt``) because the pipeline needs
    its roll, road mask and status whatever the modality.

    Args:
        name: ``"tdisp" | "disparity" | "normal" | "elevation" | "hha"``.
        disparity: (H, W) float32 disparity, pixels, at the source resolution
            (after any crop); 0/NaN/inf/negative are invalid.
        intrinsics: ``kernels.Intrinsics`` of that image.
        roll: fixed-rig roll, radians (see :func:`kernels.transform_disparity`).
        options: DT options.
        device: ``"auto" | "cpu" | "cuda"``.
        dt: a DT already computed for this disparity (skips the DT).
        road: the rig's calibrated road model ``(a0 px, a1 px/px)`` for a
            degraded fit (see :func:`kernels.transform_disparity`); the
            modality then uses that model (T-Disp, ground plane). Ignored
            with ``dt``.

    Returns:
        :class:`ModalityResult` with ``data`` (c, H, W) float32.

    Raises:
        ValueError: unknown modality name or bad disparity shape.
        TypeError: bad dtype or intrinsics.
    """
    if name not in MODALITY_CHANNELS:
        raise ValueError(f"unknown modality {name!r}; choose from {sorted(MODALITY_CHANNELS)}")
    disp = _check_disparity(disparity)
    intr = _check_intrinsics(intrinsics)
    if dt is None:
        dt = transform_disparity(disp, roll=roll, device=device, options=options, road=road)
    elif dt.tdisp.shape != disp.shape:
        raise ValueError(f"dt was computed for shape {dt.tdisp.shape}, disparity is {disp.shape}")
    if name == "tdisp":
        data = dt.tdisp[None]
    elif name == "disparity":
        data = _sanitize(disp)[None]
    elif name == "normal":
        data = surface_normals(disp, intr, device=device)
    elif name == "elevation":
        data = elevation(disp, intr, dt)[None]
    else:
        data = hha(disp, intr, dt, device=device)
    return ModalityResult(name=name, data=np.ascontiguousarray(data, dtype=np.float32), dt=dt)


def coefficient_of_variation(feature: np.ndarray, mask: np.ndarray) -> float | np.ndarray:
    """c_v = sigma / |mu| of a feature over a mask (the paper's road uniformity measure).

    Args:
        feature: (H, W) or (c, H, W) array.
        mask: (H, W) bool, e.g. the drivable-area label; pixels where the
            feature is non-finite are left out.

    Returns:
        A float for (H, W) input, a (c,) float64 array (per channel) for
        (c, H, W); NaN where the mask selects nothing.

    Raises:
        ValueError: shapes do not match.
    """
    feat = np.asarray(feature)
    m = np.asarray(mask)
    if m.dtype != np.bool_:
        raise TypeError(f"mask must be bool, got {m.dtype}")
    if feat.ndim not in (2, 3) or feat.shape[-2:] != m.shape:
        raise ValueError(f"feature {feat.shape} must be (H, W) or (c, H, W) with mask "
                         f"{m.shape} as (H, W)")
    planes = feat[None] if feat.ndim == 2 else feat
    out = np.full(planes.shape[0], np.nan)
    for i, plane in enumerate(planes):
        vals = plane[m].astype(np.float64)
        vals = vals[np.isfinite(vals)]
        if vals.size:
            mu = vals.mean()
            out[i] = vals.std() / abs(mu) if mu != 0 else np.inf
    return float(out[0]) if feat.ndim == 2 else out
