"""The DT's CPU kernels (numba, ``@njit(cache=True)``) and the CPU backend.

Stage 1 (``_vdisparity``), the Hough search of stage 2 (``_hough_search``
over ``_hough_cells``, used by ``road_line.py``), the strip votes and the
strips' line of stage 3 (``_strip_votes``, ``_strip_fit``), the road sums of stages 3-4
(``_road_sums``) and the transform of stage 5 (``_apply``); see
``kernels/transform/__init__.py`` for the stages. :class:`CpuBackend` puts
them behind the interface the driver uses (``driver.Backend``);
``kernels/transform/cuda.py`` is the same interface on the GPU.

Tested by ``tests/kernels/test_transform.py`` against the numpy reference
``tests/helpers/dt_reference.py``, and by ``tests/kernels/test_precompile.py``
(cache loading after ``edge-kernels precompile``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

# importing kernels.jit applies DFM_EDGE_NUMBA_CACHE to numba's config; it only has to
# run before the @njit decorators below (numba binds each kernel's cache there)
from kernels import jit as _jit  # noqa: F401
from kernels.transform.pairwise import block_sum, peak_window

__all__ = ["CpuBackend"]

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
def _slope_peak(cell_v: np.ndarray, cell_b: np.ndarray, cell_w: np.ndarray, slope: float,
                inv_bin: float, rows: int, n_bins: int, win: int, acc: np.ndarray
                ) -> tuple[int, int]:
    """(intercept bin, window count) of the best window at one slope (first maximum).

    Every cell votes with its count for the bin of the line at the bottom row,
    ``floor((b + 0.5) + slope / bin_width (rows - 1 - v))``; a window is the
    ``2 win + 1`` bins around a bin (clipped). ``acc``: (n_bins + 1,) int64
    scratch. The score of stage 2 is the count times the slope (> 0), so the
    first maximum of the count is the first maximum of the score.
    """
    s_bin = slope * inv_bin
    acc[:] = 0
    for j in range(cell_v.shape[0]):
        x = (cell_b[j] + 0.5) + s_bin * (rows - 1 - cell_v[j])
        e = int(math.floor(x))
        if e >= 0 and e < n_bins:
            acc[e] += cell_w[j]
    window = 0                           # count of bins [e - win, e + win], clipped
    for b in range(min(win, n_bins)):
        window += acc[b]
    best_e, best = 0, -1
    for e in range(n_bins):
        if e + win < n_bins:
            window += acc[e + win]
        if e - win - 1 >= 0:
            window -= acc[e - win - 1]
        if window > best:
            best = window
            best_e = e
    return best_e, best


@njit(cache=True)
def _hough_search(hist: np.ndarray, min_cell: int, slopes: np.ndarray, inv_bin: float,
                  coarse_step: int, win: int) -> tuple[int, int, float]:
    """Stage 2's coarse-to-fine search: (slope index, intercept bin, score); index -1: no cell.

    The coarse pass scores every ``coarse_step``-th slope of ``slopes``
    ((n_slopes,) float64, pixels per row), the fine pass every slope within
    ``coarse_step - 1`` of the best; ties go to the smaller slope, then the
    smaller intercept (the first maximum).
    """
    cv, cb, cw = _hough_cells(hist, min_cell)
    if cv.shape[0] == 0:
        return -1, 0, 0.0
    rows, n_bins = hist.shape
    n = slopes.shape[0]
    acc = np.empty(n_bins + 1, np.int64)
    best_k, best_e, best_s = 0, 0, -math.inf
    for k in range(0, n, coarse_step):
        e, count = _slope_peak(cv, cb, cw, slopes[k], inv_bin, rows, n_bins, win, acc)
        if count * slopes[k] > best_s:
            best_k, best_e, best_s = k, e, count * slopes[k]
    centre = best_k
    best_s = -math.inf
    for k in range(max(0, centre - coarse_step + 1), min(n, centre + coarse_step)):
        e, count = _slope_peak(cv, cb, cw, slopes[k], inv_bin, rows, n_bins, win, acc)
        if count * slopes[k] > best_s:
            best_k, best_e, best_s = k, e, count * slopes[k]
    return best_k, best_e, best_s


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


_block_sum = njit(cache=True)(block_sum)
_peak_window = njit(cache=True)(peak_window)


@njit(cache=True)
def _pairwise_sum(a: np.ndarray, lo: int, n: int) -> float:
    """Sum of ``a[lo:lo + n]`` (float64) in numpy's pairwise order, so results equal ``.sum()``.

    numpy: under 8 values a loop; up to 128, 8 interleaved partial sums then a
    tree (:func:`_block_sum`); above, the two halves (cut at a multiple of 8)
    summed recursively and added. The recursion runs on an explicit stack
    (numba's cache cannot load a recursive function: it crashed).
    """
    if n <= 128:
        return _block_sum(a, lo, n)
    size = 128
    f_lo = np.empty(size, np.int64)          # frames: range, stage (0 new, 1 left done)
    f_n = np.empty(size, np.int64)
    f_stage = np.zeros(size, np.int64)
    f_left = np.zeros(size)
    f_lo[0], f_n[0], top = lo, n, 1
    value = 0.0
    while top > 0:
        i = top - 1
        if f_n[i] <= 128 or f_stage[i] == 2:
            value = _block_sum(a, f_lo[i], f_n[i]) if f_n[i] <= 128 else value
            top -= 1
            if top > 0:                        # hand the value to the parent frame
                p = top - 1
                if f_stage[p] == 0:
                    f_left[p] = value
                    f_stage[p] = 1
                else:
                    value = f_left[p] + value
                    f_stage[p] = 2
            continue
        half = f_n[i] // 2
        half -= half % 8
        if f_stage[i] == 0:
            f_lo[top], f_n[top], f_stage[top] = f_lo[i], half, 0
        else:
            f_lo[top], f_n[top], f_stage[top] = f_lo[i] + half, f_n[i] - half, 0
        top += 1
    return value


@njit(cache=True)
def _masked_sum(a: np.ndarray, b: np.ndarray, c: np.ndarray, keep: np.ndarray,
                buf: np.ndarray) -> float:
    """numpy's ``(a * b * c)[keep].sum()`` of (k,) float64 arrays (``buf``: (k,) scratch)."""
    n = 0
    for k in range(a.shape[0]):
        if keep[k]:
            buf[n] = a[k] * b[k] * c[k]
            n += 1
    return _pairwise_sum(buf, 0, n)


@njit(cache=True)
def _strip_peaks(acc: np.ndarray, win: int, bin_width: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Per strip the votes of the best ``2 win + 1``-bin window and its centroid, pixels.

    ``acc``: (n_strips, n_bins) int64 votes. Returns (n_strips,) float64
    votes and centres; the centroid of bins ``b`` weighted by their votes is
    at the bins' centres ``(b + 0.5) bin_width`` (first maximum on ties).
    """
    k_strips, n_bins = acc.shape
    votes = np.empty(k_strips)
    centre = np.empty(k_strips)
    buf = np.empty(2 * win + 1)
    for k in range(k_strips):
        window = 0
        for b in range(min(win, n_bins)):
            window += acc[k, b]
        peak, best = 0, -1
        for e in range(n_bins):
            if e + win < n_bins:
                window += acc[k, e + win]
            if e - win - 1 >= 0:
                window -= acc[k, e - win - 1]
            if window > best:
                best = window
                peak = e
        n, weight = _peak_window(acc, k, peak, win, n_bins, buf)
        centre[k] = _pairwise_sum(buf, 0, n) / max(weight, 1) * bin_width
        votes[k] = best
    return votes, centre


@njit(cache=True)
def _strip_fit(acc: np.ndarray, w: int, win: int, bin_width: float, line_tol: float
               ) -> tuple[bool, float, float]:
    """Stage 3's weighted line through the strips' vote peaks: (ok, p_bottom, pu).

    See ``road_line._strip_plane`` (the interpretation). Sums in numpy's
    order (:func:`_masked_sum`), so the result is that of the numpy form it
    replaced, bit for bit.
    """
    k_strips = acc.shape[0]
    votes, centre = _strip_peaks(acc, win, bin_width)
    uc = np.empty(k_strips)
    ones = np.ones(k_strips)
    buf = np.empty(k_strips)
    best = 0.0
    for k in range(k_strips):
        first = (k * w + k_strips - 1) // k_strips
        last = ((k + 1) * w + k_strips - 1) // k_strips - 1
        uc[k] = (first + last) / 2.0 - (w - 1) / 2.0
        best = max(best, votes[k])
    keep = np.empty(k_strips, np.bool_)
    for k in range(k_strips):
        keep[k] = best > 0 and votes[k] >= 0.25 * best
    p_bottom, pu, ok = 0.0, 0.0, False
    for _ in range(2):
        if keep.sum() < 2:
            return False, 0.0, 0.0
        sw = _masked_sum(votes, ones, ones, keep, buf)
        su = _masked_sum(votes, uc, ones, keep, buf)
        suu = _masked_sum(votes, uc, uc, keep, buf)
        sd = _masked_sum(votes, centre, ones, keep, buf)
        sud = _masked_sum(votes, uc, centre, keep, buf)
        det = sw * suu - su * su
        if not det > 0:
            return False, 0.0, 0.0
        pu = (sw * sud - su * sd) / det
        p_bottom = (sd - pu * su) / sw
        ok = True
        for k in range(k_strips):
            keep[k] = keep[k] and abs(centre[k] - (p_bottom + pu * uc[k])) <= 2 * line_tol
    return ok, p_bottom, pu


# ----------------------------------------------------------------------------- backend


class CpuBackend:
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

    @staticmethod
    def road_line(handle: np.ndarray, opts: Any) -> tuple[int, tuple[float, float] | None]:
        """(valid samples, road line or None): v-disparity, count and Hough (stages 1-2)."""
        from kernels.transform.road_line import host_road_line

        hist = _vdisparity(handle, 1.0 / opts.bin_width, opts.n_bins, opts.max_disparity,
                           opts.fit_stride)
        return host_road_line(hist, _count(hist), opts)

    @staticmethod
    def strip_plane(handle: np.ndarray, c1: float, shape: tuple[int, int], opts: Any
                    ) -> tuple[float, float] | None:
        """(p_bottom, pu) of the strips' bottom-row votes, or None (stage 3)."""
        from kernels.transform.road_line import _strip_plane

        votes = _strip_votes(handle, c1, 1.0 / opts.bin_width, opts.n_bins,
                             opts.max_disparity, opts.roll_strips, opts.fit_stride)
        return _strip_plane(votes, c1, shape, opts)
