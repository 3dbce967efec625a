"""The DT's road-line search on the GPU: Hough voting and the strip plane stay on the device.

The same stages as ``road_line.py`` (stage 2: :func:`_hough_line`; stage 3:
:func:`_strip_plane`), written so that only their scalars come back to the host:

- ``_k_cells``: the v-disparity cells with at least ``min_cell_count`` pixels,
  compacted with an atomic counter (their order does not matter: the votes are
  integer sums);
- ``_k_hough``: one block per slope; the block's threads add the cells' votes
  into a shared int32 accumulator (``cuda.atomic.add``, exact), then one thread
  forms the prefix sums and scans the windows for the best intercept, with the
  CPU kernel's float64 score and "first maximum wins" rule;
- ``_k_pick``: the first maximum over the slopes (the fine pass reads it on the
  device, so the coarse and fine passes run back to back without a host copy);
- ``_k_strip_plane``: one thread replays ``_strip_plane`` on the strip votes,
  with numpy's pairwise summation order for the masked sums
  (:mod:`kernels.transform.pairwise`), so the coarse plane is the CPU's to the last bit.

Float64 is used for the per-cell intercepts and the scores, as the CPU does
(a few thousand cells, not pixels). Tested by ``tests/kernels/test_transform_cuda.py``
under the simulator (results equal to the CPU functions).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import cuda, float64, int32, int64

from kernels import jit as _jit  # noqa: F401  (numba cache set-up)
from kernels.transform import cuda_buffers as buffers
from kernels.transform.options import DTOptions
from kernels.transform.pairwise import block_sum, peak_window

__all__ = ["MAX_BINS", "MAX_STRIPS", "device_line", "device_strip_plane"]

MAX_BINS = 1024
"""Largest ``n_bins`` the device search takes (shared accumulator size); more falls back."""
MAX_STRIPS = 64
"""Largest ``roll_strips`` the device strip plane takes."""
_MAX_WINDOW = 129
_ACC = MAX_BINS + 1        # shared accumulator length (numba needs a plain constant)
_THREADS = 32          # per Hough block: a few thousand cells at most


@cuda.jit(cache=True)
def _k_cells(hist, min_cell, count, cells):  # noqa: ANN001
    """Compact the cells ``hist[v, b] >= min_cell`` into ``cells`` (v, b, votes)."""
    b, v = cuda.grid(2)
    h, n_bins = hist.shape
    if v < h and b < n_bins:
        c = hist[v, b]
        if c >= min_cell:
            j = cuda.atomic.add(count, 0, 1)
            cells[j, 0] = v
            cells[j, 1] = b
            cells[j, 2] = c


@cuda.jit(cache=True)
def _k_hough(cells, count, slopes, start_in, fine, step, n_slopes, inv_bin, rows, n_bins,
             win, best):  # noqa: ANN001
    """Block i scores slope index ``k`` (coarse: ``i * step``; fine: around ``start_in``).

    ``best[i] = (k, e, score)``; ``score = -1`` for a block without a slope.
    """
    acc = cuda.shared.array(_ACC, int32)
    i = cuda.blockIdx.x
    tid = cuda.threadIdx.x
    if fine:
        k = max(0, int64(start_in[0]) - step + 1) + i
        last = min(n_slopes, int64(start_in[0]) + step)
    else:
        k = i * step
        last = n_slopes
    for e in range(tid, n_bins + 1, cuda.blockDim.x):
        acc[e] = 0
    cuda.syncthreads()
    if k < last:
        s_bin = slopes[k] * inv_bin
        for j in range(tid, count[0], cuda.blockDim.x):
            x = (float64(cells[j, 1]) + 0.5) + s_bin * (rows - 1 - cells[j, 0])
            e = int64(math.floor(x))
            if e >= 0 and e < n_bins:
                cuda.atomic.add(acc, e, int32(cells[j, 2]))
    cuda.syncthreads()
    if tid == 0:
        best[i, 0] = k
        best[i, 1] = 0
        best[i, 2] = -1.0
        if k < last:
            total = 0                     # acc[e] becomes csum[e + 1]
            for e in range(n_bins):
                total += acc[e]
                acc[e] = total
            for e in range(n_bins):
                lo = max(e - win, 0)
                hi = min(e + win + 1, n_bins)
                upper = acc[hi - 1]
                lower = acc[lo - 1] if lo > 0 else 0
                score = (upper - lower) * slopes[k]
                if score > best[i, 2]:
                    best[i, 2] = score
                    best[i, 1] = e


@cuda.jit(cache=True)
def _k_pick(best, n, out):  # noqa: ANN001
    """``out = (k, e, score)`` of the first maximum score among ``best[:n]``."""
    if cuda.grid(1) == 0:
        j = 0
        for i in range(1, n):
            if best[i, 2] > best[j, 2]:
                j = i
        out[0] = best[j, 0]
        out[1] = best[j, 1]
        out[2] = best[j, 2]


def device_line(hist: Any, opts: DTOptions) -> tuple[float, float] | None:
    """Road line (c0, c1) of a device v-disparity histogram; 3 scalars come back.

    Same result as ``road_line._hough_line`` on the host copy of ``hist``.
    """
    rows, n_bins = hist.shape
    cells = buffers.buffer("cells", (rows * n_bins, 3), np.int32)
    count = buffers.zeros("cells_count", (1,), np.int32)
    _k_cells[((n_bins + 15) // 16, (rows + 15) // 16), (16, 16)](
        hist, int(opts.min_cell_count), count, cells)
    slopes = buffers.constant("slopes", (opts.min_slope, opts.max_slope, opts.n_slopes),
                              opts.slope_grid)
    step = int(opts.coarse_step)
    n_coarse = (opts.n_slopes + step - 1) // step
    common = (int(step), int(opts.n_slopes), 1.0 / opts.bin_width, int(rows), int(n_bins),
              int(opts.window_bins))
    best = buffers.buffer("hough_best", (max(n_coarse, 2 * step - 1), 3), np.float64)
    coarse = buffers.buffer("hough_coarse", (3,), np.float64)
    pick = buffers.buffer("hough_pick", (3,), np.float64)
    _k_hough[n_coarse, _THREADS](cells, count, slopes, coarse, False, *common, best)
    _k_pick[1, 1](best, n_coarse, coarse)         # read by the fine pass on the device
    _k_hough[2 * step - 1, _THREADS](cells, count, slopes, coarse, True, *common, best)
    _k_pick[1, 1](best, 2 * step - 1, pick)
    k, e, score = pick.copy_to_host()
    if score <= 0:
        return None
    c1 = float(opts.slope_grid()[int(k)])
    return (e + 0.5) * opts.bin_width - c1 * (rows - 1), c1


# ----------------------------------------------------------------------------- strip plane


_np_sum = cuda.jit(device=True)(block_sum)
_peak_window = cuda.jit(device=True)(peak_window)


@cuda.jit(device=True)
def _masked_sum(a, b, c, keep, k_strips, buf):  # noqa: ANN001
    """numpy's ``(a * b * c)[keep].sum()`` (b, c may be all ones)."""
    n = 0
    for k in range(k_strips):
        if keep[k]:
            buf[n] = a[k] * b[k] * c[k]
            n += 1
    return _np_sum(buf, 0, n)


@cuda.jit(cache=True)
def _k_strip_plane(acc, h, w, win, bin_width, line_tol, out):  # noqa: ANN001
    """``out = (p_bottom, pu, ok)``: ``road_line._strip_plane`` on the device."""
    if cuda.grid(1) != 0:
        return
    k_strips, n_bins = acc.shape
    votes = cuda.local.array(MAX_STRIPS, float64)
    centre = cuda.local.array(MAX_STRIPS, float64)
    uc = cuda.local.array(MAX_STRIPS, float64)
    ones = cuda.local.array(MAX_STRIPS, float64)
    keep = cuda.local.array(MAX_STRIPS, int32)
    buf = cuda.local.array(_MAX_WINDOW, float64)
    best_votes = 0.0
    for k in range(k_strips):
        peak, peak_score = 0, -1
        for e in range(n_bins):
            lo, hi = max(e - win, 0), min(e + win + 1, n_bins)
            score = 0
            for b in range(lo, hi):
                score += acc[k, b]
            if score > peak_score:
                peak, peak_score = e, score
        n, weight = _peak_window(acc, k, peak, win, n_bins, buf)
        centre[k] = _np_sum(buf, 0, n) / max(weight, 1) * bin_width
        votes[k] = float64(peak_score)
        best_votes = max(best_votes, votes[k])
        first = (k * w + k_strips - 1) // k_strips
        last = ((k + 1) * w + k_strips - 1) // k_strips - 1
        uc[k] = (first + last) / 2.0 - (w - 1) / 2.0
        ones[k] = 1.0
    for k in range(k_strips):
        keep[k] = 1 if (best_votes > 0 and votes[k] >= 0.25 * best_votes) else 0
    out[2] = 0.0
    for _ in range(2):
        kept = 0
        for k in range(k_strips):
            kept += keep[k]
        if kept < 2:
            out[2] = 0.0
            return
        sw = _masked_sum(votes, ones, ones, keep, k_strips, buf)
        su = _masked_sum(votes, uc, ones, keep, k_strips, buf)
        suu = _masked_sum(votes, uc, uc, keep, k_strips, buf)
        sd = _masked_sum(votes, centre, ones, keep, k_strips, buf)
        sud = _masked_sum(votes, uc, centre, keep, k_strips, buf)
        det = sw * suu - su * su
        if not det > 0:
            out[2] = 0.0
            return
        pu = (sw * sud - su * sd) / det
        out[0] = (sd - pu * su) / sw
        out[1] = pu
        out[2] = 1.0
        for k in range(k_strips):
            if abs(centre[k] - (out[0] + pu * uc[k])) > 2 * line_tol:
                keep[k] = 0


def device_strip_plane(acc: Any, shape: tuple[int, int], opts: DTOptions
                       ) -> tuple[float, float] | None:
    """(p_bottom, pu) of device strip votes, or None; 3 scalars come back.

    Same result as ``road_line._strip_plane`` on the host copy of ``acc``.
    """
    out = buffers.buffer("strip_plane", (3,), np.float64)
    h, w = shape
    _k_strip_plane[1, 1](acc, int(h), int(w), int(opts.window_bins), float(opts.bin_width),
                         float(opts.line_tolerance), out)
    p_bottom, pu, ok = out.copy_to_host()
    return (float(p_bottom), float(pu)) if ok else None
