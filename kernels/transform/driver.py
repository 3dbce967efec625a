"""The DT driver: validation, :func:`transform_disparity`, :func:`v_disparity`.

One call runs the stages of ``kernels/transform/__init__.py`` on a backend
(``cpu.CpuBackend``, or ``cuda.CudaBackend`` for ``device="cuda"``):
v-disparity and the valid-pixel count (:func:`_run`), the road line and
coarse plane (``road_line.py``), the annealed refit on inliers
(:func:`_anneal`), the last all-pixel fit (:func:`_final_fit`), the status
checks (:func:`_status`) and the transform (:func:`_finish`), or the
constant-model fallback (:func:`_fallback`). A degraded fit given the rig's
road model is rebuilt from it (``rig_road.py``).

Tested by ``tests/kernels/test_transform.py`` (parity with the numpy
reference ``tests/helpers/dt_reference.py``, synthetic ground truth, the
GMRP frames, bad inputs) and ``tests/kernels/test_transform_rig_road.py``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from kernels import jit as _jit
from kernels.transform.cpu import CpuBackend, _vdisparity
from kernels.transform.options import DTOptions, DTResult
from kernels.transform.rig_road import rig_road_result
from kernels.transform.road_line import coarse_plane
from kernels.transform.solver import _solve, _truncated_std_ratio

__all__ = ["Backend", "transform_disparity", "v_disparity"]


class Backend(Protocol):
    """The kernels a DT backend provides (``cpu.CpuBackend``, ``cuda.CudaBackend``).

    ``handle`` is the frame as ``prepare`` returns it (``cpu.CpuFrame``, or a
    device array uploaded once per call); every other method returns host
    numpy arrays. Centred coordinates ``uc = u - (W-1)/2``, ``vc = v - (H-1)/2``.
    """

    name: str

    def prepare(self, disp: np.ndarray) -> Any:
        """The (H, W) float32 frame in the backend's memory."""

    def to_host(self, handle: Any) -> np.ndarray:
        """The prepared frame as a host (H, W) float32 array."""

    def road_sums(self, handle: Any, q0: float, pu: float, pv: float, tol: float,
                  max_d: float, stride: int) -> np.ndarray:
        """(10,) float64 road sums of the pixels within ``tol`` of ``q0 + pu uc + pv vc``."""

    def apply(self, handle: Any, q0: float, pu: float, pv: float, delta: float, eps: float,
              tol: float, max_d: float) -> tuple[np.ndarray, np.ndarray]:
        """(H, W) float32 T-Disp and (H, W) bool road mask of the model."""

    def strip_votes(self, handle: Any, c1: float, inv_bin: float, n_bins: int, max_d: float,
                    n_strips: int, stride: int) -> np.ndarray:
        """(n_strips, n_bins) int64 bottom-row votes per vertical strip."""

    def road_line(self, handle: Any, opts: DTOptions) -> tuple[int, tuple[float, float] | None]:
        """Stages 1-2: (valid pixels sampled every fit_stride, road line (c0, c1) or None;
        None also when the samples are too few for ``min_pixels``)."""

    def strip_plane(self, handle: Any, c1: float, shape: tuple[int, int], opts: DTOptions
                    ) -> tuple[float, float] | None:
        """Stage 3: (p_bottom, pu) of the strips' bottom-row votes, or None."""


@dataclass(frozen=True)
class _Frame:
    """One DT call: the backend, the prepared frame and what every stage reads."""

    backend: Backend
    handle: Any
    shape: tuple[int, int]
    opts: DTOptions
    roll: float | None
    output: str = "host"

    @property
    def centre(self) -> tuple[float, float]:
        """(u0, v0) = ((W-1)/2, (H-1)/2), the origin of the centred coordinates."""
        h, w = self.shape
        return (w - 1) / 2.0, (h - 1) / 2.0


@dataclass(frozen=True)
class _Fit:
    """A road model ``f = q0 + pu uc + pv vc`` (centred coordinates) and its fit.

    Attributes:
        q0: pixels; pu: pixels per column; pv: pixels per row.
        theta: roll, radians; a1: pixels per pixel (``pu = -a1 sin``, ``pv = a1 cos``).
        sigma: estimated noise std of the road disparities, pixels (NaN: no fit).
        inliers: pixels summed by the fit.
        iterations: refits run after the coarse fit.
    """

    q0: float
    pu: float
    pv: float
    theta: float
    a1: float
    sigma: float
    inliers: int
    iterations: int


def _check_disparity(disparity: Any) -> np.ndarray:
    if not isinstance(disparity, np.ndarray):
        raise TypeError(
            f"disparity must be a numpy array (H, W) float32, got {type(disparity).__name__}"
        )
    if disparity.ndim != 2 or disparity.shape[0] < 1 or disparity.shape[1] < 1:
        raise ValueError(f"disparity must be 2-D (H, W) with H, W >= 1, got shape "
                         f"{disparity.shape}")
    if disparity.dtype == np.float32:
        return np.ascontiguousarray(disparity)
    if disparity.dtype in (np.float64, np.float16):
        return np.ascontiguousarray(disparity, dtype=np.float32)
    raise TypeError(
        f"disparity dtype {disparity.dtype} is not floating; pass float32 pixels "
        "(e.g. fixed-point uint16 disparity: d.astype(np.float32) / 16)"
    )


_DEFAULT_OPTIONS = DTOptions()      # frozen: shared by every call without options (its
                                    # validation costs ~20 us, a fifth of a refit)


def _resolve_options(options: Any, delta: float | None, overrides: dict[str, Any]
                     ) -> DTOptions:
    opts = options if options is not None else _DEFAULT_OPTIONS
    if not isinstance(opts, DTOptions):
        raise TypeError(f"options must be a DTOptions, got {type(opts).__name__}")
    if delta is not None:
        overrides["delta"] = delta
    if overrides:
        unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(DTOptions)})
        if unknown:
            raise TypeError(f"unknown DT option(s) {unknown}; see DTOptions")
        opts = dataclasses.replace(opts, **overrides)
    return opts


def _check_roll(roll: Any) -> float | None:
    if roll is None:
        return None
    if not isinstance(roll, (int, float, np.floating)) or not math.isfinite(roll):
        raise ValueError(f"roll={roll!r} must be a finite angle in radians or None")
    return float(roll)


def _check_road(road: Any) -> tuple[float, float] | None:
    if road is None:
        return None
    if not isinstance(road, (tuple, list)) or len(road) != 2:
        raise TypeError(f"road={road!r} must be a pair (a0 px, a1 px/px) or None")
    for name, value in zip(("a0", "a1"), road):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                             np.floating)):
            raise TypeError(f"road {name}={value!r} must be a number")
        if not math.isfinite(value):
            raise ValueError(f"road {name}={value!r} must be finite")
    return float(road[0]), float(road[1])


def transform_disparity(disparity: np.ndarray, *, roll: float | None = None,
                        delta: float | None = None, device: str = "auto",
                        options: DTOptions | None = None,
                        road: tuple[float, float] | None = None,
                        output: str = "host", **overrides: Any) -> DTResult:
    """Transformed disparity (T-Disp) of one frame, with the fitted road model.

    Args:
        disparity: (H, W) float32 disparity, pixels; 0, negative, NaN and inf
            are invalid. float64/float16 are converted to float32. With
            ``device="cuda"`` it may be a device array (CUDA array interface,
            float32, C-contiguous), used without a copy.
        roll: fixed-rig mode: theta from calibration, radians; only ``a`` is
            fitted per frame. None fits theta too.
        delta: overrides ``options.delta`` (pixels).
        device: ``"auto"`` (CUDA when numba sees a GPU), ``"cpu"`` or ``"cuda"``.
        options: :class:`DTOptions` (defaults when None).
        road: the rig's calibrated road model ``(a0 pixels, a1 pixels per
            pixel)``, or None. Used only when the fit degrades: T-Disp, road
            mask, coeffs and roll (``roll``, or 0) then come from this model
            (``kernels/transform/rig_road.py``), the status becomes
            ``"<degraded status>; rig road model used"`` (``ok`` stays False)
            and ``has_road`` is True. Without it a degraded fit keeps the
            constant fallback model.
        output: ``"host"`` (numpy ``tdisp`` / ``road_mask``) or ``"device"``:
            with ``device="cuda"`` they stay on the GPU as device arrays (CUDA
            array interface) for a consumer on the GPU; only the scalars of the
            result came back.
        **overrides: single DTOptions fields, e.g. ``refine_iterations=4``.

    Returns:
        :class:`DTResult`; never raises on degenerate content (see its ``status``).

    Raises:
        TypeError: disparity is not a floating numpy array, a bad option type,
            or ``road`` is not a pair of numbers.
        ValueError: disparity is not 2-D, bad option values, unknown device,
            a non-finite ``roll`` or a non-finite ``road`` coefficient.
    """
    if output not in ("host", "device"):
        raise ValueError(f"output={output!r} must be 'host' or 'device'")
    opts = _resolve_options(options, delta, overrides)
    roll = _check_roll(roll)
    road = _check_road(road)
    backend = _backend(device)
    if _is_device_array(disparity):
        if backend.name != "cuda":
            raise TypeError("disparity is a CUDA device array; pass device='cuda' (or a "
                            "numpy array for the CPU)")
        handle = _check_device_disparity(backend.prepare(disparity))
        shape = tuple(handle.shape)
    else:
        disp = _check_disparity(disparity)
        handle, shape = backend.prepare(disp), disp.shape
    if output == "device" and backend.name != "cuda":
        raise ValueError("output='device' needs device='cuda' (the CPU result is on the host)")
    result = _run(backend, handle, shape, opts, roll, output)
    if road is not None and not result.ok:
        host = backend.to_host(handle)
        fixed = rig_road_result(host, road, roll, opts, result.status)
        if output == "device":
            from numba import cuda

            fixed = dataclasses.replace(fixed, tdisp=cuda.to_device(fixed.tdisp),
                                        road_mask=cuda.to_device(fixed.road_mask))
        return fixed
    return result


def _is_device_array(value: Any) -> bool:
    """A CUDA device array (CUDA array interface; numba's simulator arrays too)."""
    return not isinstance(value, np.ndarray) and (
        hasattr(value, "__cuda_array_interface__") or hasattr(value, "copy_to_host"))


def _check_device_disparity(handle: Any) -> Any:
    if len(handle.shape) != 2 or handle.shape[0] < 1 or handle.shape[1] < 1:
        raise ValueError(f"disparity must be 2-D (H, W) with H, W >= 1, got shape "
                         f"{tuple(handle.shape)}")
    if np.dtype(handle.dtype) != np.float32:
        raise TypeError(f"a device disparity must be float32, got {handle.dtype}")
    if not handle.is_c_contiguous():
        raise ValueError("a device disparity must be C-contiguous")
    return handle


def _backend(device: str) -> Any:
    if _jit.resolve_device(device) == "cuda":
        from kernels.transform import cuda

        return cuda.CudaBackend
    return CpuBackend


def _run(backend: Backend, handle: Any, shape: tuple[int, int], opts: DTOptions,
         roll: float | None, output: str = "host") -> DTResult:
    """All stages on one prepared frame (see the module docstring)."""
    frame = _Frame(backend, handle, shape, opts, roll, output)
    stride = opts.fit_stride
    n_valid, line = backend.road_line(handle, opts)
    n_fit = n_valid * stride * stride           # valid pixels, estimated from the samples
    if n_fit < opts.min_pixels:
        what = "no valid disparity" if n_fit == 0 else (
            f"only ~{n_fit} valid disparities (min_pixels={opts.min_pixels})")
        return _fallback(frame, what)
    if line is None:
        return _fallback(frame, "no road line in the v-disparity image")
    # coarse road: a band around a plane with the line's slope; its u-gradient from the
    # given roll, else from the strips (0 when they do not agree: the v-disparity line)
    q0, pu, pv = coarse_plane(backend, handle, shape, line, opts, roll)
    fit, n_coarse = _anneal(frame, q0, pu, pv)
    if fit is None:
        return _fallback(frame, "road fit is singular or has too few pixels "
                                f"({n_coarse} in the coarse band)", line)
    fit = _final_fit(frame, fit)
    return _finish(frame, fit, _status(fit, n_fit, opts, roll), line)


def _window(opts: DTOptions, k: float, sigma: float) -> tuple[float, float]:
    """Inlier window of k sigmas (clipped) and the noise std it keeps, in sigmas."""
    tol = min(max(k * sigma, opts.min_inlier_tolerance), opts.max_inlier_tolerance)
    return tol, (_truncated_std_ratio(tol / sigma) if sigma > 0 else 1.0)


def _anneal(frame: _Frame, q0: float, pu: float, pv: float) -> tuple[_Fit | None, int]:
    """The coarse fit on the band around (q0, pu, pv), then the refits on inliers (stage 4).

    Returns:
        (the last fit, 0), or (None, pixels in the coarse band) when the
        coarse fit is singular or has too few pixels. A later refit that
        fails keeps the previous fit.
    """
    opts, roll = frame.opts, frame.roll
    stride = opts.fit_stride
    u0, v0 = frame.centre
    tol, ratio = opts.line_tolerance, 1.0     # window; noise std it keeps (coarse: none)
    k_used = math.inf                         # window of the current fit, in sigmas
    fit = None
    for it in range(opts.refine_iterations + 1):
        sums = frame.backend.road_sums(frame.handle, q0, pu, pv, tol, opts.max_disparity,
                                       stride)
        new = _solve(sums, roll) if sums[0] * stride * stride >= opts.min_pixels else None
        if new is None:
            if fit is None:
                return None, int(sums[0])
            break                               # keep the previous fit
        theta, q0_new, a1, msr = new
        pu_new, pv_new = -a1 * math.sin(theta), a1 * math.cos(theta)
        # the model's largest move at the image corners (+-u0, +-v0): the signs
        # that add up, |dq0| + u0 |dpu| + v0 |dpv|
        moved = abs(q0_new - q0) + u0 * abs(pu_new - pu) + v0 * abs(pv_new - pv)
        q0, pu, pv = q0_new, pu_new, pv_new
        fit = _Fit(q0, pu, pv, theta, a1, math.sqrt(msr) / ratio, int(sums[0]), it)
        if it == opts.refine_iterations or (
                moved < opts.convergence and k_used == opts.inlier_sigma):
            break
        k_used = max(opts.inlier_sigma, opts.start_sigma - it * opts.sigma_step)
        tol, ratio = _window(opts, k_used, fit.sigma)
    return fit, 0


def _final_fit(frame: _Frame, fit: _Fit) -> _Fit:
    """With ``fit_stride > 1``, one last fit on every pixel of the final window."""
    opts = frame.opts
    if opts.fit_stride <= 1:
        return fit
    tol, ratio = _window(opts, opts.inlier_sigma, fit.sigma)
    sums = frame.backend.road_sums(frame.handle, fit.q0, fit.pu, fit.pv, tol,
                                   opts.max_disparity, 1)
    new = _solve(sums, frame.roll) if sums[0] >= opts.min_pixels else None
    if new is None:
        return fit
    theta, q0, a1, msr = new
    return dataclasses.replace(fit, q0=q0, pu=-a1 * math.sin(theta), pv=a1 * math.cos(theta),
                               theta=theta, a1=a1, sigma=math.sqrt(msr) / ratio,
                               inliers=int(sums[0]))


def _status(fit: _Fit, n_fit: int, opts: DTOptions, roll: float | None) -> str:
    """``"ok"`` or ``"degraded: <reason>"`` of a fitted model (the checks after stage 4)."""
    a1, theta, sigma, n_in = fit.a1, fit.theta, fit.sigma, fit.inliers
    status = "ok"
    if a1 < opts.min_slope / 2:
        status = (f"degraded: flat road model (a1={a1:.3g} px/px < min_slope/2); "
                  "no ground plane in view")
    elif roll is None and abs(theta) > opts.max_abs_roll:
        status = (f"degraded: roll {math.degrees(theta):.1f} deg exceeds max_abs_roll "
                  f"{math.degrees(opts.max_abs_roll):.1f} deg")
    elif sigma > opts.max_residual_std:
        status = (f"degraded: road residual std {sigma:.2f} px exceeds max_residual_std "
                  f"{opts.max_residual_std:g} px; no clean ground plane")
    elif n_in < opts.min_road_fraction * n_fit:
        status = (f"degraded: the road fit holds {100.0 * n_in / n_fit:.1f} % of the valid "
                  f"pixels (min_road_fraction {opts.min_road_fraction:g}); little road in view")
    return status


def _finish(frame: _Frame, fit: _Fit, status: str, line: tuple[float, float] | None
            ) -> DTResult:
    """Stage 5: T-Disp and road mask of the model, and the result."""
    opts = frame.opts
    u0, v0 = frame.centre
    sigma = fit.sigma
    tol = _window(opts, opts.mask_sigma, sigma)[0] if math.isfinite(sigma) else -1.0
    args = (frame.handle, fit.q0, fit.pu, fit.pv, opts.delta, opts.epsilon, tol,
            opts.max_disparity)
    tdisp, mask = (frame.backend.apply(*args, host=False) if frame.output == "device"
                   else frame.backend.apply(*args))
    a0 = fit.q0 - fit.pu * u0 - fit.pv * v0
    return DTResult(tdisp=tdisp, roll=float(fit.theta), coeffs=(float(a0), float(fit.a1)),
                    road_mask=mask, inliers=int(fit.inliers), residual_std=float(sigma),
                    status=status, delta=opts.delta, line=line, iterations=fit.iterations,
                    device=frame.backend.name)


def _fallback(frame: _Frame, reason: str, line: tuple[float, float] | None = None) -> DTResult:
    """Degraded result with the constant model at the mean valid disparity: f = mean, a1 = 0."""
    sums = frame.backend.road_sums(frame.handle, 0.0, 0.0, 0.0, math.inf,
                                   frame.opts.max_disparity, 1)
    mean = float(sums[3] / sums[0]) if sums[0] > 0 else 0.0
    theta = frame.roll if frame.roll is not None else 0.0
    fit = _Fit(mean, 0.0, 0.0, theta, 0.0, math.nan, 0, 0)
    return _finish(frame, fit, f"degraded: {reason}", line)


def v_disparity(disparity: np.ndarray, options: DTOptions | None = None, *,
                stride: int = 1) -> np.ndarray:
    """The v-disparity histogram of stage 1.

    Args:
        disparity: (H, W) float32 disparity, pixels (0/NaN/inf/negative invalid).
        options: bin width and range (``DTOptions`` defaults when None).
        stride: count every stride-th row and column (the DT uses
            ``options.fit_stride``); 1 counts every pixel.

    Returns:
        (H, n_bins) int32; ``[v, b]`` counts row-v pixels with
        ``floor(d / bin_width) == b`` and ``d < max_disparity``.
    """
    disp = _check_disparity(disparity)
    opts = options or DTOptions()
    if not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride={stride!r} must be an int >= 1")
    return _vdisparity(disp, 1.0 / opts.bin_width, opts.n_bins, opts.max_disparity, stride)
