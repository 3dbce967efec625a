"""The DT's CPU kernels (numba, ``@njit(cache=True)``) and the CPU backend.

Stage 1 (``_sample``: the v-disparity, and the valid samples it counted,
compacted), the Hough search of stage 2 (``_hough_search`` over
``_hough_cells``, used by ``road_line.py``), the strip votes and the strips'
line of stage 3 (``_sample_votes``, ``_strip_fit``), the road sums of stages
3-4 (``_sample_sums`` on the samples, ``_road_sums`` on the frame for the
last all-pixel fit) and the transform of stage 5 (``_apply``); see
``kernels/transform/__init__.py`` for the stages. :class:`CpuBackend` puts
them behind the interface the driver uses (``driver.Backend``); its handle,
:class:`CpuFrame`, keeps stage 1's samples for the later passes.
``kernels/transform/cuda.py`` is the same interface on the GPU.

Speed (320x480, one AVX2 core, ``tools/bench_kernels.py``): the refits and
the strip votes read the compacted samples (contiguous float32 disparities
and int32 columns) instead of a strided frame; the sums are branch-free
float64 loops that vectorise; the T-Disp is float32 arithmetic.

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
def _sample(disp: np.ndarray, inv_bin: float, n_bins: int, max_d: float, stride: int
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stage 1's pass: the v-disparity and the valid samples it counted, compacted.

    Visits every ``stride``-th row and column (from 0); a sample is valid
    when ``0 < d < max_d``. Returns ``hist`` ((H, n_bins) int32, the
    unsampled rows 0, so row indices remain image rows), ``row_ptr``
    ((ceil(H / stride) + 1,) int64: the samples of sampled row ``i`` are
    ``[row_ptr[i], row_ptr[i + 1])``), ``cols`` ((n,) int32 column of each
    sample) and ``vals`` ((n,) float32 disparity, pixels). The refits and
    the strip votes then read ``n`` contiguous samples instead of a strided
    frame (``_sample_sums``, ``_sample_votes``).
    """
    h, w = disp.shape
    n_rows = (h + stride - 1) // stride
    n_cols = (w + stride - 1) // stride
    hist = np.zeros((h, n_bins), np.int32)
    row_ptr = np.empty(n_rows + 1, np.int64)
    cols = np.empty(n_rows * n_cols, np.int32)
    vals = np.empty(n_rows * n_cols, np.float32)
    n = 0
    for i in range(n_rows):
        v = i * stride
        row_ptr[i] = n
        for u in range(0, w, stride):
            x = disp[v, u]
            d = np.float64(x)
            if d > 0.0 and d < max_d:
                b = int(d * inv_bin)
                if b >= n_bins:
                    b = n_bins - 1
                hist[v, b] += 1
                cols[n] = u
                vals[n] = x
                n += 1
    row_ptr[n_rows] = n
    return hist, row_ptr, cols[:n], vals[:n]


@njit(cache=True)
def _vdisparity(disp: np.ndarray, inv_bin: float, n_bins: int, max_d: float,
                stride: int) -> np.ndarray:
    """(H, n_bins) int32 v-disparity of valid disparities below max_d (``_sample``'s hist)."""
    return _sample(disp, inv_bin, n_bins, max_d, stride)[0]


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


@njit(cache=True, fastmath={"reassoc"}, inline="always")
def _row_sums(vals: np.ndarray, cols: np.ndarray, u0: float, base: float, pu: float,
              tol: float, acc: np.ndarray, vc: float) -> None:
    """Add the road sums of one row's samples (at ``vc``) to ``acc`` (10,) float64.

    ``vals``: (n,) float32 disparities, each valid (``0 < d < max_d``: the
    samples of ``_sample``) or NaN (``_road_sums``' rows), which no window
    keeps; ``cols``: (n,) int32 columns. A sample counts when
    ``|d - (base + pu uc)| <= tol``. Only the window is tested here: a
    validity test in the loop mixes float32 and float64 lanes and cost 40 %
    of it. Branch-free (a rejected sample adds exact zeros) over whole arrays
    indexed from 0 (numba then drops the negative-index wrap, which would
    turn the loads into gathers), so the loop vectorises; the int32 column
    converts to float64 in vector registers, which int64 cannot without
    AVX-512.
    """
    n = 0.0
    su = 0.0
    sd = 0.0
    su2 = 0.0
    sdu = 0.0
    sdd = 0.0
    for j in range(vals.shape[0]):
        d = np.float64(vals[j])
        uc = np.float64(cols[j]) - u0
        r = d - (base + pu * uc)
        keep = abs(r) <= tol
        dk = d if keep else 0.0
        uk = uc if keep else 0.0
        n += 1.0 if keep else 0.0
        su += uk
        sd += dk
        su2 += uk * uk
        sdu += dk * uk
        sdd += dk * dk
    acc[0] += n
    acc[1] += su
    acc[2] += vc * n
    acc[3] += sd
    acc[4] += su2
    acc[5] += vc * vc * n
    acc[6] += sdu
    acc[7] += vc * sd
    acc[8] += vc * su
    acc[9] += sdd


@njit(cache=True, fastmath={"reassoc"})
def _road_sums(disp: np.ndarray, q0: float, pu: float, pv: float, tol: float,
               max_d: float, stride: int) -> np.ndarray:
    """The ten road sums over valid pixels with ``|d - f| <= tol``.

    ``f = (q0 + pv vc) + pu uc`` with centred coordinates ``uc = u - (W-1)/2``,
    ``vc = v - (H-1)/2``; only every ``stride``-th row and column (from 0)
    is visited. Returns (10,) float64: n, Su, Sv, Sd, Su2, Sv2, Sdu, Sdv,
    Suv, Sdd (in centred coordinates). Each row is first copied with its
    invalid pixels (not ``0 < d < max_d``) set to NaN, which no window keeps
    (``|NaN| <= tol`` is false, also for ``tol = inf``), in one float32 pass;
    then ``_row_sums`` tests the window only.
    """
    h, w = disp.shape
    u0 = (w - 1) / 2.0
    v0 = (h - 1) / 2.0
    n_cols = (w + stride - 1) // stride
    cols = np.empty(n_cols, np.int32)
    for j in range(n_cols):
        cols[j] = j * stride
    row = np.empty(n_cols, np.float32)
    zero, nan = np.float32(0.0), np.float32(np.nan)
    top = np.float32(max_d)                  # the least float32 >= max_d: for a float32 d,
    if np.float64(top) < max_d:              # d < top exactly when d < max_d
        top = np.nextafter(top, np.float32(np.inf))
    out = np.zeros(10)
    for v in range(0, h, stride):
        if stride == 1:
            src = disp[v]
            for j in range(n_cols):
                x = src[j]
                row[j] = x if (x > zero) & (x < top) else nan
        else:
            for j in range(n_cols):
                x = disp[v, j * stride]
                row[j] = x if (x > zero) & (x < top) else nan
        vc = v - v0
        _row_sums(row, cols, u0, q0 + pv * vc, pu, tol, out, vc)
    return out


@njit(cache=True, fastmath={"reassoc"})
def _sample_sums(row_ptr: np.ndarray, cols: np.ndarray, vals: np.ndarray, h: int, w: int,
                 stride: int, q0: float, pu: float, pv: float, tol: float) -> np.ndarray:
    """``_road_sums`` at ``stride`` over the compacted samples of ``_sample`` (same sums;
    the samples' bound ``max_d`` is the one they were taken below)."""
    u0 = (w - 1) / 2.0
    v0 = (h - 1) / 2.0
    out = np.zeros(10)
    for i in range(row_ptr.shape[0] - 1):
        vc = i * stride - v0
        lo, hi = row_ptr[i], row_ptr[i + 1]
        _row_sums(vals[lo:hi], cols[lo:hi], u0, q0 + pv * vc, pu, tol, out, vc)
    return out


@njit(cache=True)
def _apply(disp: np.ndarray, q0: float, pu: float, pv: float, delta: float, eps: float,
           tol: float, max_d: float) -> tuple[np.ndarray, np.ndarray]:
    """T-Disp (float32, 0 on invalid) and road mask (|d - f| <= tol) of the model.

    In float32 arithmetic, as the output is float32: the row term
    ``q0 + pv vc`` and the column term ``pu uc`` are evaluated in float64 and
    rounded to float32 once, then ``r = d - (row + column)``,
    ``max(r + delta, eps)`` and ``|r| <= tol`` run in float32, branch-free,
    so the loop vectorises 8 pixels wide on AVX2 (2.6x the float64 loop).
    A T-Disp value is within a few float32 ulps of the float64 form (5e-6 px
    at 30 px); only a pixel within that of the mask's edge can flip.
    ``cuda._k_apply`` runs the same float32 operations.
    """
    h, w = disp.shape
    u0 = (w - 1) / 2.0
    v0 = (h - 1) / 2.0
    out = np.empty((h, w), np.float32)
    mask = np.empty((h, w), np.bool_)
    column = np.empty(w, np.float32)
    for u in range(w):
        column[u] = pu * (u - u0)
    delta32, eps32, tol32 = np.float32(delta), np.float32(eps), np.float32(tol)
    max32, zero, inf = np.float32(max_d), np.float32(0.0), np.float32(np.inf)
    for v in range(h):
        row = np.float32(q0 + pv * (v - v0))
        for u in range(w):
            d = disp[v, u]
            valid = (d > zero) & (d < inf)
            r = d - (row + column[u])
            t = r + delta32
            out[v, u] = (t if t > eps32 else eps32) if valid else zero
            mask[v, u] = valid & (d < max32) & (abs(r) <= tol32)
    return out, mask


@njit(cache=True)
def _sample_votes(row_ptr: np.ndarray, cols: np.ndarray, vals: np.ndarray, h: int, w: int,
                  stride: int, c1: float, inv_bin: float, n_bins: int, n_strips: int
                  ) -> np.ndarray:
    """``_strip_votes`` over the compacted samples of ``_sample`` taken at ``stride``."""
    acc = np.zeros((n_strips, n_bins), np.int64)
    strip = np.empty(w, np.int64)
    for u in range(w):
        strip[u] = u * n_strips // w
    for i in range(row_ptr.shape[0] - 1):
        lift = c1 * (h - 1 - i * stride)
        for j in range(row_ptr[i], row_ptr[i + 1]):
            e = int((np.float64(vals[j]) + lift) * inv_bin)      # > 0: truncation is the floor
            if e < n_bins:
                acc[strip[cols[j]], e] += 1
    return acc


@njit(cache=True)
def _strip_votes(disp: np.ndarray, c1: float, inv_bin: float, n_bins: int, max_d: float,
                 n_strips: int, stride: int) -> np.ndarray:
    """Per vertical strip, votes for the road line's disparity at the bottom row.

    A valid pixel (every ``stride``-th row and column) in column ``u`` belongs
    to strip ``u * n_strips // W`` and votes for bin
    ``floor((d + c1 (H - 1 - v)) / bin_width)``. Returns (n_strips, n_bins) int64.
    The frame's samples (``_sample``, one histogram bin) through ``_sample_votes``.
    """
    h, w = disp.shape
    _, row_ptr, cols, vals = _sample(disp, 1.0, 1, max_d, stride)
    return _sample_votes(row_ptr, cols, vals, h, w, stride, c1, inv_bin, n_bins, n_strips)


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


class CpuFrame:
    """The CPU backend's handle: the frame and, after stage 1, its compacted samples.

    ``disp``: (H, W) float32 disparity, pixels. ``samples``: None, or the
    ``(row_ptr, cols, vals)`` of ``_sample`` at ``stride`` below ``max_d``,
    which the refits and the strip votes at that stride and bound read.
    """

    __slots__ = ("disp", "samples", "stride", "max_d")

    def __init__(self, disp: np.ndarray) -> None:
        self.disp = disp
        self.samples: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.stride = 0
        self.max_d = 0.0

    def sampled(self, stride: int, max_d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray
                                                          ] | None:
        """The samples when they were taken at ``stride`` below ``max_d``, else None."""
        if self.samples is not None and stride == self.stride and max_d == self.max_d:
            return self.samples
        return None


class CpuBackend:
    """numba CPU kernels behind the interface the DT driver uses."""

    name = "cpu"

    @staticmethod
    def prepare(disp: np.ndarray) -> CpuFrame:
        return CpuFrame(disp)

    @staticmethod
    def to_host(handle: CpuFrame) -> np.ndarray:
        return handle.disp

    @staticmethod
    def road_sums(handle: CpuFrame, q0: float, pu: float, pv: float, tol: float,
                  max_d: float, stride: int) -> np.ndarray:
        samples = handle.sampled(stride, max_d)
        if samples is None:
            return _road_sums(handle.disp, q0, pu, pv, tol, max_d, stride)
        h, w = handle.disp.shape
        return _sample_sums(*samples, h, w, stride, q0, pu, pv, tol)

    @staticmethod
    def apply(handle: CpuFrame, q0: float, pu: float, pv: float, delta: float, eps: float,
              tol: float, max_d: float) -> tuple[np.ndarray, np.ndarray]:
        return _apply(handle.disp, q0, pu, pv, delta, eps, tol, max_d)

    @staticmethod
    def strip_votes(handle: CpuFrame, c1: float, inv_bin: float, n_bins: int, max_d: float,
                    n_strips: int, stride: int) -> np.ndarray:
        samples = handle.sampled(stride, max_d)
        if samples is None:
            return _strip_votes(handle.disp, c1, inv_bin, n_bins, max_d, n_strips, stride)
        h, w = handle.disp.shape
        return _sample_votes(*samples, h, w, stride, c1, inv_bin, n_bins, n_strips)

    @staticmethod
    def road_line(handle: CpuFrame, opts: Any) -> tuple[int, tuple[float, float] | None]:
        """(valid samples, road line or None): v-disparity, count and Hough (stages 1-2).

        Keeps the pass's compacted samples on ``handle`` for the later stages.
        """
        from kernels.transform.road_line import host_road_line

        hist, row_ptr, cols, vals = _sample(handle.disp, 1.0 / opts.bin_width, opts.n_bins,
                                            opts.max_disparity, opts.fit_stride)
        handle.samples = (row_ptr, cols, vals)
        handle.stride, handle.max_d = opts.fit_stride, opts.max_disparity
        return host_road_line(hist, int(vals.shape[0]), opts)

    @classmethod
    def strip_plane(cls, handle: CpuFrame, c1: float, shape: tuple[int, int], opts: Any
                    ) -> tuple[float, float] | None:
        """(p_bottom, pu) of the strips' bottom-row votes, or None (stage 3)."""
        from kernels.transform.road_line import _strip_plane

        votes = cls.strip_votes(handle, c1, 1.0 / opts.bin_width, opts.n_bins,
                                opts.max_disparity, opts.roll_strips, opts.fit_stride)
        return _strip_plane(votes, c1, shape, opts)
