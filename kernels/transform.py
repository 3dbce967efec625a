"""Disparity transformation (DT, paper Eq. 1-3; BRIEF §5) as numba kernels.

``D_t = D_o - f(p, a, theta) + delta`` with the road model
``f = a0 + a1 (v cos(theta) - u sin(theta))``, ``u`` the column and ``v``
the row (0-based, origin top-left), ``theta`` the rig roll angle.

The project's reading of the algorithm, stage by stage:

1. **v-disparity.** ``hist[v, b]`` counts the valid pixels of row ``v``
   whose disparity falls in bin ``b = floor(d / bin_width)``; valid means
   finite, > 0 and < ``max_disparity`` (larger values are transformed but
   never fitted). Like the refits it visits every ``fit_stride``-th row and
   column.
2. **Road line by Hough voting** (``d = c0 + c1 v`` in the v-disparity
   image). Cells with at least ``min_cell_count`` pixels vote, with their
   count, for every slope of a geometric grid of ``n_slopes`` slopes in
   [``min_slope``, ``max_slope``] (pixels of disparity per row): the vote
   goes to the intercept bin of the line at the bottom row. A line's score
   is the sum of its votes over a window of ``2 w + 1`` intercept bins
   (``w = round(line_tolerance / bin_width)``) **multiplied by the slope**,
   i.e. the line integral of the histogram along the disparity axis rather
   than along the rows. Without that factor a tall vertical line (a wall or
   backdrop at constant disparity filling the upper image) outvotes the
   road whenever it covers more rows than the ground; with it a vertical
   structure scores at most ``(2 w + 1)`` row-widths while the road scores
   its disparity span. The search runs on every ``coarse_step``-th slope,
   then on all slopes around the best one. Ties go to the smaller slope,
   then the smaller intercept.
3. **Coarse roll and drivable area.** The road line's slope holds in every
   vertical strip of the image but, under roll, its intercept does not: the
   road's disparity at the bottom row moves linearly with ``u``
   (``pu = -a1 sin(theta)``). The valid pixels of each of ``roll_strips``
   strips vote, at the line's slope, for that bottom-row disparity; a
   weighted line through the strips' vote peaks gives ``pu``
   (:func:`_strip_plane`). Without it a rolled wide image smears the road in
   v-disparity over ``a1 sin(theta) W`` pixels (29 px at 1242 columns and
   5 deg) and a band around the line keeps only a narrow, biased strip. With
   ``roll`` given, ``pu = -c1 tan(theta)``. The coarse road is the valid
   pixels within ``line_tolerance`` of that plane. The closed form of Fan et
   al. (T-ITS, BRIEF §5) is evaluated on their sums (n, Su, Sv, Sd, Su2, Sv2,
   Sdu, Sdv, Suv, plus Sdd for the residual). ``theta`` solves
   ``A sin(2 theta) + B cos(2 theta) + C = 0``; the two roots
   (``2 theta = atan2(A, B) +- acos(-C / hypot(A, B))``) are the brief's
   ``atan((A +- sqrt(A^2 + B^2 - C^2)) / (B - C))`` without its division by
   ``B - C``; the root maximising ``d^T T (T^T T)^-1 T^T d`` (minimising
   E(theta), Eq. 2) is kept, then ``a = (T^T T)^-1 T^T d`` (Eq. 3).
   Coordinates are centred on the image centre for conditioning (only a0
   changes, converted back).
4. **Refinement on inliers**, at most ``refine_iterations`` times: pixels
   with ``|d - f| <= k sigma`` (clipped to [``min_inlier_tolerance``,
   ``max_inlier_tolerance``]) are refitted. ``k`` anneals from
   ``start_sigma`` by ``sigma_step`` per iteration down to ``inlier_sigma``
   (a wide first window recovers the whole road from the coarse strip; a
   narrow final one keeps out low obstacles and the wall/ground junction,
   whose disparities are closest to the road's). ``sigma`` is the RMS
   residual of the previous fit divided by the standard deviation of a unit
   normal truncated to its window, i.e. a consistent estimate of the noise
   std. It stops early once the model moves less than ``convergence``
   pixels at every image corner. The coarse fit and the refits sum every
   ``fit_stride``-th row and column (default 2: a quarter of the pixels, for
   speed); a last fit with the final window uses every pixel. With ``roll``
   given (fixed rig) every fit keeps ``theta`` and solves ``a`` only.
5. **Transform**: ``D_t = max(D_o - f + delta, epsilon)`` on valid pixels,
   ``0`` on invalid ones (0, NaN, inf, negative), so a valid pixel never
   reads as invalid. ``delta`` is pinned (default 30 px, as in the public
   code) so T-Disp values are comparable between frames and models. The
   road mask is the valid pixels within ``mask_sigma * sigma`` of the model.

Degraded inputs never raise: too few valid pixels, no road line, a
singular fit, a flat model (``a1 < min_slope / 2``), an implausible roll
(> ``max_abs_roll``), a residual std above ``max_residual_std`` or a fit
holding under ``min_road_fraction`` of the valid pixels give
``status = "degraded: <reason>"``. When no model
can be fitted the DT falls back to the constant model ``f = mean valid
disparity`` (``coeffs = (mean, 0)``), so T-Disp stays defined.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

# importing kernels.jit applies DFM_EDGE_NUMBA_CACHE to numba's config; it only has to
# run before the @njit decorators below (numba binds each kernel's cache there)
from kernels import jit as _jit

__all__ = [
    "DTOptions",
    "DTResult",
    "transform_disparity",
    "v_disparity",
]


# ----------------------------------------------------------------------------- options


@dataclass(frozen=True)
class DTOptions:
    """Parameters of the disparity transformation (hashable: usable as a cache key).

    Attributes:
        delta: the pinned shift delta of Eq. 1, pixels.
        epsilon: floor of valid T-Disp values after the shift, pixels (> 0).
        max_disparity: disparities at or above this are not fitted, pixels.
        bin_width: v-disparity bin width, pixels.
        min_cell_count: v-disparity cells with fewer pixels cast no vote.
        min_slope: smallest road-line slope searched, pixels of disparity per row.
        max_slope: largest road-line slope searched, pixels per row.
        n_slopes: size of the geometric slope grid.
        coarse_step: the coarse Hough pass uses every coarse_step-th slope.
        line_tolerance: half-width of the Hough window and of the coarse
            road band, pixels.
        roll_strips: vertical strips for the coarse roll (stage 3); 1 turns
            it off (the band then follows the v-disparity line).
        refine_iterations: maximum number of refits on inliers.
        fit_stride: the v-disparity, the strip votes, the coarse fit and the
            refits visit every fit_stride-th row and column; one last fit on
            all pixels follows (1 = all pixels throughout).
        start_sigma: inlier window of the first refit, in sigmas.
        sigma_step: the window shrinks by this many sigmas per refit.
        inlier_sigma: final (smallest) inlier window, in sigmas.
        mask_sigma: window of the returned road mask, in sigmas.
        min_inlier_tolerance: smallest inlier / mask window, pixels.
        max_inlier_tolerance: largest inlier / mask window, pixels.
        convergence: stop refining when the model moves less than this at
            every image corner, pixels.
        min_pixels: fewer valid or road pixels than this degrade the result.
        max_abs_roll: a fitted |theta| above this degrades the result, radians.
        max_residual_std: a road residual std above this degrades the result,
            pixels (the default, half of ``max_inlier_tolerance``, means the
            inlier window saturated: no clean plane in view).
        min_road_fraction: fewer final inliers than this fraction of the
            valid pixels degrade the result (little or no road in view).
    """

    delta: float = 30.0
    epsilon: float = 0.01
    max_disparity: float = 256.0
    bin_width: float = 1.0
    min_cell_count: int = 2
    min_slope: float = 0.02
    max_slope: float = 2.0
    n_slopes: int = 256
    coarse_step: int = 4
    line_tolerance: float = 1.5
    roll_strips: int = 4
    refine_iterations: int = 8
    fit_stride: int = 2
    start_sigma: float = 2.5
    sigma_step: float = 1.0
    inlier_sigma: float = 1.5
    mask_sigma: float = 3.0
    min_inlier_tolerance: float = 0.25
    max_inlier_tolerance: float = 4.0
    convergence: float = 1e-2
    min_pixels: int = 64
    max_abs_roll: float = math.radians(20.0)
    max_residual_std: float = 2.0
    min_road_fraction: float = 0.1

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            want_int = f.type in ("int", int)
            if want_int:
                if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                    raise TypeError(f"DTOptions.{f.name}={value!r} must be an int")
                object.__setattr__(self, f.name, int(value))
            else:
                if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                    raise TypeError(f"DTOptions.{f.name}={value!r} must be a number")
                if not math.isfinite(float(value)):
                    raise ValueError(f"DTOptions.{f.name}={value!r} must be finite")
                object.__setattr__(self, f.name, float(value))
        positive = ("epsilon", "max_disparity", "bin_width", "min_slope", "line_tolerance",
                    "inlier_sigma", "mask_sigma", "min_inlier_tolerance", "convergence",
                    "max_abs_roll", "max_residual_std", "min_road_fraction", "n_slopes",
                    "coarse_step", "min_cell_count", "min_pixels", "fit_stride", "roll_strips")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"DTOptions.{name}={getattr(self, name)!r} must be > 0")
        for name in ("delta", "refine_iterations", "sigma_step"):
            if getattr(self, name) < 0:
                raise ValueError(f"DTOptions.{name}={getattr(self, name)!r} must be >= 0")
        if self.max_slope <= self.min_slope:
            raise ValueError(f"DTOptions.max_slope={self.max_slope} must exceed "
                             f"min_slope={self.min_slope}")
        if self.max_inlier_tolerance < self.min_inlier_tolerance:
            raise ValueError(f"DTOptions.max_inlier_tolerance={self.max_inlier_tolerance} is "
                             f"below min_inlier_tolerance={self.min_inlier_tolerance}")
        if self.start_sigma < self.inlier_sigma:
            raise ValueError(f"DTOptions.start_sigma={self.start_sigma} is below "
                             f"inlier_sigma={self.inlier_sigma}")

    @property
    def n_bins(self) -> int:
        """Number of v-disparity bins, ``ceil(max_disparity / bin_width)``."""
        return int(math.ceil(self.max_disparity / self.bin_width))

    @property
    def window_bins(self) -> int:
        """Hough window half-width in bins, ``round(line_tolerance / bin_width)``."""
        return int(self.line_tolerance / self.bin_width + 0.5)

    def slope_grid(self) -> np.ndarray:
        """(n_slopes,) float64 geometric grid of road-line slopes, pixels per row (read-only)."""
        return _slope_grid(self.min_slope, self.max_slope, self.n_slopes)

    def replace(self, **changes: Any) -> DTOptions:
        """A copy with some fields changed (unknown names raise TypeError)."""
        return dataclasses.replace(self, **changes)


@functools.lru_cache(maxsize=8)
def _slope_grid(low: float, high: float, n: int) -> np.ndarray:
    grid = np.geomspace(low, high, n)
    grid.flags.writeable = False
    return grid


@dataclass(frozen=True)
class DTResult:
    """Output of :func:`transform_disparity`.

    Attributes:
        tdisp: (H, W) float32 T-Disp, pixels; ``>= epsilon`` on valid pixels, 0 on invalid.
        roll: theta, radians (the given one in fixed-rig mode).
        coeffs: (a0 pixels, a1 pixels per pixel) of the road model, image
            origin at the top-left pixel.
        road_mask: (H, W) bool, valid pixels within ``mask_sigma`` sigmas of the model.
        inliers: number of pixels of the final fit (the ``inlier_sigma`` window).
        residual_std: sigma, the estimated std of road disparities about the
            model, pixels (NaN when nothing could be fitted).
        status: ``"ok"`` or ``"degraded: <reason>"``.
        delta: the delta used, pixels.
        line: (c0, c1) of the v-disparity road line ``d = c0 + c1 v``, or None.
        iterations: refits run after the coarse fit (the final all-pixel fit
            of ``fit_stride > 1`` not counted).
        device: ``"cpu"`` or ``"cuda"``.
    """

    tdisp: np.ndarray
    roll: float
    coeffs: tuple[float, float]
    road_mask: np.ndarray
    inliers: int
    residual_std: float
    status: str
    delta: float
    line: tuple[float, float] | None
    iterations: int
    device: str

    @property
    def ok(self) -> bool:
        """True when ``status == "ok"``."""
        return self.status == "ok"

    @property
    def plane(self) -> tuple[float, float, float]:
        """The model as a disparity plane ``d = p0 + pu u + pv v``: (p0, pu, pv)."""
        a0, a1 = self.coeffs
        return a0, -a1 * math.sin(self.roll), a1 * math.cos(self.roll)

    def road_disparity(self) -> np.ndarray:
        """(H, W) float64 model disparity ``f(u, v)``, pixels."""
        h, w = self.tdisp.shape
        p0, pu, pv = self.plane
        return p0 + pu * np.arange(w, dtype=np.float64)[None, :] + pv * np.arange(
            h, dtype=np.float64)[:, None]


# ----------------------------------------------------------------------------- CPU kernels
#
# Serial on purpose: every pass is short and memory-bound (0.04-0.5 ms at 320x480 to
# 375x1242); a second thread saves little of that, while each fork-join costs tens of
# microseconds and, on a board where another process or inference threads hold a core,
# a parallel region can stall for a whole scheduler slice (measured: 20-40 ms per pass
# on this 2-core machine under load, against 0.2 ms serial).


@njit(cache=True)
def _vdisparity(disp: np.ndarray, inv_bin: float, n_bins: int, max_d: float,
                stride: int) -> np.ndarray:
    """(H, n_bins) int32 v-disparity of valid disparities below max_d.

    Only every ``stride``-th row and column (from 0) is counted; the other
    rows stay 0, so row indices remain image rows.
    """
    h, w = disp.shape
    hist = np.zeros((h, n_bins), np.int32)
    for v in range(0, h, stride):
        for u in range(0, w, stride):
            d = np.float64(disp[v, u])
            if d > 0.0 and d < max_d:
                b = int(d * inv_bin)
                if b >= n_bins:
                    b = n_bins - 1
                hist[v, b] += 1
    return hist


@njit(cache=True)
def _hough_scores(cell_v: np.ndarray, cell_b: np.ndarray, cell_w: np.ndarray,
                  ks: np.ndarray, slopes: np.ndarray, inv_bin: float, rows: int,
                  n_bins: int, win: int) -> tuple[np.ndarray, np.ndarray]:
    """Best intercept bin and score per slope index in ``ks``."""
    n = ks.shape[0]
    best_e = np.zeros(n, np.int64)
    best_s = np.full(n, -1.0)
    for i in range(n):
        k = ks[i]
        s_bin = slopes[k] * inv_bin
        acc = np.zeros(n_bins + 1, np.int64)
        for j in range(cell_v.shape[0]):
            x = (cell_b[j] + 0.5) + s_bin * (rows - 1 - cell_v[j])
            e = int(math.floor(x))
            if e >= 0 and e < n_bins:
                acc[e] += cell_w[j]
        # prefix sums: csum[e] = sum(acc[:e])
        csum = np.zeros(n_bins + 1, np.int64)
        for e in range(n_bins):
            csum[e + 1] = csum[e] + acc[e]
        for e in range(n_bins):
            lo = max(e - win, 0)
            hi = min(e + win + 1, n_bins)
            score = (csum[hi] - csum[lo]) * slopes[k]
            if score > best_s[i]:
                best_s[i] = score
                best_e[i] = e
    return best_e, best_s


@njit(cache=True)
def _count(hist: np.ndarray) -> int:
    """Total of an int32 histogram (int64)."""
    total = 0
    for v in range(hist.shape[0]):
        for b in range(hist.shape[1]):
            total += hist[v, b]
    return total


@njit(cache=True)
def _hough_cells(hist: np.ndarray, min_cell: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row, bin and count of every v-disparity cell with at least ``min_cell`` pixels."""
    h, n_bins = hist.shape
    count = 0
    for v in range(h):
        for b in range(n_bins):
            if hist[v, b] >= min_cell:
                count += 1
    cv = np.empty(count, np.int64)
    cb = np.empty(count, np.int64)
    cw = np.empty(count, np.int64)
    j = 0
    for v in range(h):
        for b in range(n_bins):
            c = hist[v, b]
            if c >= min_cell:
                cv[j] = v
                cb[j] = b
                cw[j] = c
                j += 1
    return cv, cb, cw


@njit(cache=True, fastmath={"reassoc"})
def _road_sums(disp: np.ndarray, q0: float, pu: float, pv: float, tol: float,
               max_d: float, stride: int) -> np.ndarray:
    """The ten road sums over valid pixels with ``|d - f| <= tol``.

    ``f = (q0 + pv vc) + pu uc`` with centred coordinates ``uc = u - (W-1)/2``,
    ``vc = v - (H-1)/2``; only every ``stride``-th row and column (from 0)
    is visited. Returns (10,) float64: n, Su, Sv, Sd, Su2, Sv2, Sdu, Sdv,
    Suv, Sdd (in centred coordinates).
    """
    h, w = disp.shape
    u0 = (w - 1) / 2.0
    v0 = (h - 1) / 2.0
    n_rows = (h + stride - 1) // stride
    rows = np.zeros((n_rows, 6))
    for i in range(n_rows):
        v = i * stride
        vc = v - v0
        base = q0 + pv * vc
        n = 0.0
        su = 0.0
        sd = 0.0
        su2 = 0.0
        sdu = 0.0
        sdd = 0.0
        for u in range(0, w, stride):
            d = np.float64(disp[v, u])
            uc = u - u0
            r = d - (base + pu * uc)
            if d > 0.0 and d < max_d and abs(r) <= tol:
                n += 1.0
                su += uc
                sd += d
                su2 += uc * uc
                sdu += d * uc
                sdd += d * d
        rows[i, 0] = n
        rows[i, 1] = su
        rows[i, 2] = sd
        rows[i, 3] = su2
        rows[i, 4] = sdu
        rows[i, 5] = sdd
    out = np.zeros(10)
    for i in range(n_rows):
        vc = i * stride - v0
        n, su, sd = rows[i, 0], rows[i, 1], rows[i, 2]
        out[0] += n
        out[1] += su
        out[2] += vc * n
        out[3] += sd
        out[4] += rows[i, 3]
        out[5] += vc * vc * n
        out[6] += rows[i, 4]
        out[7] += vc * sd
        out[8] += vc * su
        out[9] += rows[i, 5]
    return out


@njit(cache=True)
def _apply(disp: np.ndarray, q0: float, pu: float, pv: float, delta: float, eps: float,
           tol: float, max_d: float) -> tuple[np.ndarray, np.ndarray]:
    """T-Disp (float32, 0 on invalid) and road mask (|d - f| <= tol) of the model."""
    h, w = disp.shape
    u0 = (w - 1) / 2.0
    v0 = (h - 1) / 2.0
    out = np.zeros((h, w), np.float32)
    mask = np.zeros((h, w), np.bool_)
    for v in range(h):
        base = q0 + pv * (v - v0)
        for u in range(w):
            d = np.float64(disp[v, u])
            if d > 0.0 and d < np.inf:
                r = d - (base + pu * (u - u0))
                t = r + delta
                out[v, u] = t if t > eps else eps
                mask[v, u] = d < max_d and abs(r) <= tol
    return out, mask


@njit(cache=True)
def _strip_votes(disp: np.ndarray, c1: float, inv_bin: float, n_bins: int, max_d: float,
                 n_strips: int, stride: int) -> np.ndarray:
    """Per vertical strip, votes for the road line's disparity at the bottom row.

    A valid pixel (every ``stride``-th row and column) in column ``u`` belongs
    to strip ``u * n_strips // W`` and votes for bin
    ``floor((d + c1 (H - 1 - v)) / bin_width)``. Returns (n_strips, n_bins) int64.
    """
    h, w = disp.shape
    acc = np.zeros((n_strips, n_bins), np.int64)
    strip = np.empty(w, np.int64)
    for u in range(w):
        strip[u] = u * n_strips // w
    for v in range(0, h, stride):
        lift = c1 * (h - 1 - v)
        for u in range(0, w, stride):
            d = np.float64(disp[v, u])
            if d > 0.0 and d < max_d:
                e = int((d + lift) * inv_bin)        # > 0: truncation is the floor
                if e < n_bins:
                    acc[strip[u], e] += 1
    return acc


# ----------------------------------------------------------------------------- host math


def _truncated_std_ratio(k: float) -> float:
    """Std of a unit normal truncated to [-k, k] (< 1): corrects RMS residuals of a window."""
    if k > 8.0:
        return 1.0
    phi = math.exp(-0.5 * k * k) / math.sqrt(2.0 * math.pi)
    mass = math.erf(k / math.sqrt(2.0))
    return math.sqrt(max(1.0 - 2.0 * k * phi / mass, 1e-12))


def _solve(sums: np.ndarray, roll: float | None) -> tuple[float, float, float, float] | None:
    """Closed-form theta (BRIEF §5) and a on the sums; None when singular.

    Returns:
        (theta, a0 in centred coordinates, a1, mean squared residual E/n).
    """
    n, su, sv, sd, su2, sv2, sdu, sdv, suv, sdd = (float(x) for x in sums)
    if n < 3:
        return None
    if roll is None:
        b0 = (sd * sd * (sv2 + su2) - 2 * sd * (sv * sdv + su * sdu)
              + n * (sdv * sdv + sdu * sdu)) / 2
        b1 = (sd * sd * (sv2 - su2) + 2 * sd * (su * sdu - sv * sdv)
              + n * (sdv * sdv - sdu * sdu)) / 2
        b2 = -sd * sd * suv + sd * (sv * sdu + su * sdv) - n * sdv * sdu
        g0 = (n * sv2 + n * su2 - sv * sv - su * su) / 2
        g1 = (n * sv2 - n * su2 - sv * sv + su * su) / 2
        g2 = sv * su - n * suv
        big_a = b1 * g0 - b0 * g1
        big_b = b0 * g2 - b2 * g0
        big_c = b1 * g2 - b2 * g1
        radius = math.hypot(big_a, big_b)
        psi = math.atan2(big_a, big_b)
        spread = math.acos(max(-1.0, min(1.0, -big_c / radius))) if radius > 0 else 0.0
        theta = 0.0
        best = -math.inf
        for phi in (psi + spread, psi - spread):
            cand = math.remainder(phi / 2.0, math.pi)     # wrap to [-pi/2, pi/2]
            num = b0 + b1 * math.cos(2 * cand) + b2 * math.sin(2 * cand)
            den = g0 + g1 * math.cos(2 * cand) + g2 * math.sin(2 * cand)
            if den > 0 and num / den > best:
                best = num / den
                theta = cand
        if best == -math.inf:
            return None
    else:
        theta = float(roll)
    c, s = math.cos(theta), math.sin(theta)
    sw = c * sv - s * su
    sdw = c * sdv - s * sdu
    sww = c * c * sv2 - 2 * c * s * suv + s * s * su2
    det = n * sww - sw * sw
    if not det > 1e-9 * n * n:
        return None
    a1 = (n * sdw - sw * sd) / det
    a0c = (sd - a1 * sw) / n
    energy = sdd - (sww * sd * sd - 2 * sw * sd * sdw + n * sdw * sdw) / det
    return theta, a0c, a1, max(energy, 0.0) / n


# ----------------------------------------------------------------------------- backends


class _CpuBackend:
    """numba CPU kernels behind the interface the DT driver uses."""

    name = "cpu"

    @staticmethod
    def prepare(disp: np.ndarray) -> np.ndarray:
        return disp

    @staticmethod
    def vdisparity(handle: np.ndarray, inv_bin: float, n_bins: int, max_d: float,
                   stride: int) -> np.ndarray:
        return _vdisparity(handle, inv_bin, n_bins, max_d, stride)

    @staticmethod
    def road_sums(handle: np.ndarray, q0: float, pu: float, pv: float, tol: float,
                  max_d: float, stride: int) -> np.ndarray:
        return _road_sums(handle, q0, pu, pv, tol, max_d, stride)

    @staticmethod
    def apply(handle: np.ndarray, q0: float, pu: float, pv: float, delta: float, eps: float,
              tol: float, max_d: float) -> tuple[np.ndarray, np.ndarray]:
        return _apply(handle, q0, pu, pv, delta, eps, tol, max_d)

    @staticmethod
    def strip_votes(handle: np.ndarray, c1: float, inv_bin: float, n_bins: int, max_d: float,
                    n_strips: int, stride: int) -> np.ndarray:
        return _strip_votes(handle, c1, inv_bin, n_bins, max_d, n_strips, stride)


def _backend(device: str) -> Any:
    if _jit.resolve_device(device) == "cuda":
        from kernels import transform_cuda

        return transform_cuda.CudaBackend
    return _CpuBackend


def _hough_line(hist: np.ndarray, opts: DTOptions) -> tuple[float, float] | None:
    """Road line (c0, c1) of the v-disparity image, or None without votes."""
    cv, cb, cw = _hough_cells(hist, opts.min_cell_count)
    if cv.shape[0] == 0:
        return None
    rows, n_bins = hist.shape
    slopes = opts.slope_grid()
    inv_bin = 1.0 / opts.bin_width
    coarse = np.arange(0, opts.n_slopes, opts.coarse_step, dtype=np.int64)
    k, e, score = _pick(coarse, *_hough_scores(cv, cb, cw, coarse, slopes, inv_bin, rows,
                                               n_bins, opts.window_bins))
    fine = np.arange(max(0, k - opts.coarse_step + 1), min(opts.n_slopes, k + opts.coarse_step),
                     dtype=np.int64)
    k, e, score = _pick(fine, *_hough_scores(cv, cb, cw, fine, slopes, inv_bin, rows, n_bins,
                                             opts.window_bins))
    if score <= 0:
        return None
    c1 = float(slopes[k])
    c0 = (e + 0.5) * opts.bin_width - c1 * (rows - 1)
    return c0, c1


def _pick(ks: np.ndarray, best_e: np.ndarray, best_s: np.ndarray) -> tuple[int, int, float]:
    i = int(np.argmax(best_s))            # first maximum: smallest slope wins ties
    return int(ks[i]), int(best_e[i]), float(best_s[i])


def _strip_plane(acc: np.ndarray, c1: float, shape: tuple[int, int], opts: DTOptions
                 ) -> tuple[float, float] | None:
    """Coarse (p_bottom, pu) of the road plane from the strips' bottom-row disparities.

    Each strip's peak is the window of ``2 w + 1`` bins with most votes; its
    position is the vote centroid in that window. The strips whose peak has
    at least a quarter of the best strip's votes are fitted with a weighted
    line ``d_bottom(u) = p_bottom + pu (u - (W-1)/2)`` (weights = votes),
    strips off it by more than ``2 line_tolerance`` are dropped and the line
    refitted. None when fewer than two strips agree.
    """
    h, w = shape
    k_strips, n_bins = acc.shape
    win = opts.window_bins
    csum = np.concatenate([np.zeros((k_strips, 1), np.int64), np.cumsum(acc, axis=1)], axis=1)
    lo = np.clip(np.arange(n_bins) - win, 0, n_bins)
    hi = np.clip(np.arange(n_bins) + win + 1, 0, n_bins)
    scores = csum[:, hi] - csum[:, lo]
    peaks = np.argmax(scores, axis=1)
    votes = scores[np.arange(k_strips), peaks].astype(np.float64)
    centre = np.empty(k_strips)
    for k in range(k_strips):
        bins = np.arange(lo[peaks[k]], hi[peaks[k]])
        weight = acc[k, bins]
        centre[k] = ((bins + 0.5) * weight).sum() / max(int(weight.sum()), 1) * opts.bin_width
    first = (np.arange(k_strips) * w + k_strips - 1) // k_strips
    last = (np.arange(1, k_strips + 1) * w + k_strips - 1) // k_strips - 1
    uc = (first + last) / 2.0 - (w - 1) / 2.0
    keep = votes >= 0.25 * votes.max() if votes.max() > 0 else np.zeros(k_strips, bool)
    fit = None
    for _ in range(2):
        if keep.sum() < 2:
            return None
        sw, su, suu = votes[keep].sum(), (votes * uc)[keep].sum(), (votes * uc * uc)[keep].sum()
        sd, sud = (votes * centre)[keep].sum(), (votes * uc * centre)[keep].sum()
        det = sw * suu - su * su
        if not det > 0:
            return None
        pu = (sw * sud - su * sd) / det
        fit = ((sd - pu * su) / sw, pu)
        keep = keep & (np.abs(centre - (fit[0] + pu * uc)) <= 2 * opts.line_tolerance)
    return fit


# ----------------------------------------------------------------------------- driver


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


def transform_disparity(disparity: np.ndarray, *, roll: float | None = None,
                        delta: float | None = None, device: str = "auto",
                        options: DTOptions | None = None, **overrides: Any) -> DTResult:
    """Transformed disparity (T-Disp) of one frame, with the fitted road model.

    Args:
        disparity: (H, W) float32 disparity, pixels; 0, negative, NaN and inf
            are invalid. float64/float16 are converted to float32.
        roll: fixed-rig mode: theta from calibration, radians; only ``a`` is
            fitted per frame. None fits theta too.
        delta: overrides ``options.delta`` (pixels).
        device: ``"auto"`` (CUDA when numba sees a GPU), ``"cpu"`` or ``"cuda"``.
        options: :class:`DTOptions` (defaults when None).
        **overrides: single DTOptions fields, e.g. ``refine_iterations=4``.

    Returns:
        :class:`DTResult`; never raises on degenerate content (see its ``status``).

    Raises:
        TypeError: disparity is not a floating numpy array, or a bad option type.
        ValueError: disparity is not 2-D, bad option values, unknown device,
            or a non-finite ``roll``.
    """
    disp = _check_disparity(disparity)
    opts = options if options is not None else DTOptions()
    if not isinstance(opts, DTOptions):
        raise TypeError(f"options must be a DTOptions, got {type(opts).__name__}")
    if delta is not None:
        overrides["delta"] = delta
    if overrides:
        unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(DTOptions)})
        if unknown:
            raise TypeError(f"unknown DT option(s) {unknown}; see DTOptions")
        opts = dataclasses.replace(opts, **overrides)
    if roll is not None:
        if not isinstance(roll, (int, float, np.floating)) or not math.isfinite(roll):
            raise ValueError(f"roll={roll!r} must be a finite angle in radians or None")
        roll = float(roll)
    backend = _backend(device)
    return _run(backend, backend.prepare(disp), disp.shape, opts, roll)


def _run(backend: Any, handle: Any, shape: tuple[int, int], opts: DTOptions,
         roll: float | None) -> DTResult:
    h, w = shape
    u0, v0 = (w - 1) / 2.0, (h - 1) / 2.0
    max_d = opts.max_disparity
    stride = opts.fit_stride
    hist = backend.vdisparity(handle, 1.0 / opts.bin_width, opts.n_bins, max_d, stride)
    n_fit = _count(hist) * stride * stride      # valid pixels, estimated from the samples

    def window(k: float, sigma: float) -> tuple[float, float]:
        """Inlier window of k sigmas (clipped) and the noise std it keeps, in sigmas."""
        tol = min(max(k * sigma, opts.min_inlier_tolerance), opts.max_inlier_tolerance)
        return tol, (_truncated_std_ratio(tol / sigma) if sigma > 0 else 1.0)

    def finish(q0: float, pu: float, pv: float, theta: float, a1: float, sigma: float,
               inliers: int, status: str, line: tuple[float, float] | None,
               iterations: int) -> DTResult:
        tol = window(opts.mask_sigma, sigma)[0] if math.isfinite(sigma) else -1.0
        tdisp, mask = backend.apply(handle, q0, pu, pv, opts.delta, opts.epsilon, tol, max_d)
        a0 = q0 - pu * u0 - pv * v0
        return DTResult(tdisp=tdisp, roll=float(theta), coeffs=(float(a0), float(a1)),
                        road_mask=mask, inliers=int(inliers), residual_std=float(sigma),
                        status=status, delta=opts.delta, line=line, iterations=iterations,
                        device=backend.name)

    def fallback(reason: str, line: tuple[float, float] | None = None) -> DTResult:
        # constant model at the mean valid disparity: f = mean, a1 = 0
        sums = backend.road_sums(handle, 0.0, 0.0, 0.0, math.inf, max_d, 1)
        mean = float(sums[3] / sums[0]) if sums[0] > 0 else 0.0
        return finish(mean, 0.0, 0.0, roll if roll is not None else 0.0, 0.0, math.nan, 0,
                      f"degraded: {reason}", line, 0)

    if n_fit < opts.min_pixels:
        what = "no valid disparity" if n_fit == 0 else (
            f"only ~{n_fit} valid disparities (min_pixels={opts.min_pixels})")
        return fallback(what)
    line = _hough_line(hist, opts)
    if line is None:
        return fallback("no road line in the v-disparity image")
    c0, c1 = line
    # coarse road: a band around a plane with the line's slope; its u-gradient from the
    # given roll, else from the strips (0 when they do not agree: the v-disparity line)
    q0, pu, pv = c0 + c1 * v0, 0.0, c1
    if roll is not None:
        pu = -c1 * math.tan(roll)
        q0 = c0 + c1 * v0                       # the line passes through the image centre
    elif opts.roll_strips > 1:
        votes = backend.strip_votes(handle, c1, 1.0 / opts.bin_width, opts.n_bins, max_d,
                                    opts.roll_strips, stride)
        strip = _strip_plane(votes, c1, shape, opts)
        if strip is not None:
            q0, pu = strip[0] - c1 * v0, strip[1]
    tol, ratio = opts.line_tolerance, 1.0     # window; noise std it keeps (coarse: none)
    k_used = math.inf                         # window of the current fit, in sigmas
    fit = None
    corners = np.array([[-u0, -v0], [u0, -v0], [-u0, v0], [u0, v0]])
    for it in range(opts.refine_iterations + 1):
        sums = backend.road_sums(handle, q0, pu, pv, tol, max_d, stride)
        new = _solve(sums, roll) if sums[0] * stride * stride >= opts.min_pixels else None
        if new is None:
            if fit is None:
                return fallback("road fit is singular or has too few pixels "
                                f"({int(sums[0])} in the coarse band)", line)
            break                               # keep the previous fit
        fit = new
        theta, q0_new, a1, msr = fit
        pu_new, pv_new = -a1 * math.sin(theta), a1 * math.cos(theta)
        moved = float(np.max(np.abs((q0_new - q0) + corners[:, 0] * (pu_new - pu)
                                    + corners[:, 1] * (pv_new - pv))))
        q0, pu, pv = q0_new, pu_new, pv_new
        n_in, iterations = int(sums[0]), it
        sigma = math.sqrt(msr) / ratio
        if it == opts.refine_iterations or (
                moved < opts.convergence and k_used == opts.inlier_sigma):
            break
        k_used = max(opts.inlier_sigma, opts.start_sigma - it * opts.sigma_step)
        tol, ratio = window(k_used, sigma)
    if stride > 1:                              # the final fit sees every pixel
        tol, ratio = window(opts.inlier_sigma, sigma)
        sums = backend.road_sums(handle, q0, pu, pv, tol, max_d, 1)
        new = _solve(sums, roll) if sums[0] >= opts.min_pixels else None
        if new is not None:
            theta, q0, a1, msr = new
            pu, pv = -a1 * math.sin(theta), a1 * math.cos(theta)
            n_in, sigma = int(sums[0]), math.sqrt(msr) / ratio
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
    return finish(q0, pu, pv, theta, a1, sigma, n_in, status, line, iterations)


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
