"""The road-line search of the DT: v-disparity Hough voting and the coarse road plane.

Stage 2 (:func:`_hough_line`: the road line ``d = c0 + c1 v`` of the
v-disparity image, scored as its line integral along the disparity axis)
and stage 3 (:func:`_strip_plane`: the roll's u-gradient from the strips'
bottom-row disparities; :func:`coarse_plane`: the plane whose band seeds the
first fit) of ``kernels/transform/__init__.py``. The per-cell work runs in
the numba kernels of ``cpu.py``; ``cuda_line.py`` runs both stages on the GPU
(``CudaBackend.road_line`` / ``strip_plane``) with the same results.

Tested by ``tests/kernels/test_transform.py`` (against ``hough_line_ref``
and ``strip_votes_ref`` of ``tests/helpers/dt_reference.py``, and the roll
of rolled synthetic scenes).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from kernels.transform.cpu import _hough_search, _strip_fit
from kernels.transform.options import DTOptions

__all__ = ["coarse_plane"]


def _hough_line(hist: np.ndarray, opts: DTOptions) -> tuple[float, float] | None:
    """Road line (c0, c1) of the v-disparity image, or None without votes.

    The search runs in one numba kernel (``cpu._hough_search``).
    """
    slopes = opts.slope_grid()
    k, e, score = _hough_search(hist, opts.min_cell_count, slopes, 1.0 / opts.bin_width,
                                opts.coarse_step, opts.window_bins)
    if k < 0 or score <= 0:
        return None
    c1 = float(slopes[k])
    c0 = (e + 0.5) * opts.bin_width - c1 * (hist.shape[0] - 1)
    return c0, c1


def _strip_plane(acc: np.ndarray, c1: float, shape: tuple[int, int], opts: DTOptions
                 ) -> tuple[float, float] | None:
    """Coarse (p_bottom, pu) of the road plane from the strips' bottom-row disparities.

    Each strip's peak is the window of ``2 w + 1`` bins with most votes; its
    position is the vote centroid in that window. The strips whose peak has
    at least a quarter of the best strip's votes are fitted with a weighted
    line ``d_bottom(u) = p_bottom + pu (u - (W-1)/2)`` (weights = votes),
    strips off it by more than ``2 line_tolerance`` are dropped and the line
    refitted. None when fewer than two strips agree. Runs in one numba
    kernel (``cpu._strip_fit``; ``acc``: (n_strips, n_bins) int64 votes).
    """
    ok, p_bottom, pu = _strip_fit(np.ascontiguousarray(acc, dtype=np.int64), int(shape[1]),
                                  opts.window_bins, opts.bin_width, opts.line_tolerance)
    return (p_bottom, pu) if ok else None


def host_road_line(hist: np.ndarray, count: int, opts: DTOptions
                   ) -> tuple[int, tuple[float, float] | None]:
    """(valid samples, road line or None) from a host histogram (the CPU backend's stage 2)."""
    if count * opts.fit_stride * opts.fit_stride < opts.min_pixels:
        return count, None
    return count, _hough_line(hist, opts)


def coarse_plane(backend: Any, handle: Any, shape: tuple[int, int], line: tuple[float, float],
                 opts: DTOptions, roll: float | None) -> tuple[float, float, float]:
    """The coarse road plane ``f = q0 + pu uc + pv vc`` (centred coordinates) of stage 3.

    A plane with the road line's slope ``pv = c1``; its u-gradient ``pu``
    from the given roll (``-c1 tan(theta)``), else from the strips
    (:func:`_strip_plane`; 0 when they do not agree: the v-disparity line).

    Args:
        backend: the DT backend (``cpu.CpuBackend`` or ``cuda.CudaBackend``).
        handle: the frame as prepared by ``backend.prepare``.
        shape: (H, W) of the frame.
        line: (c0, c1) of :func:`_hough_line`, pixels and pixels per row.
        opts: the DT options.
        roll: fixed-rig theta, radians, or None.

    Returns:
        (q0, pu, pv): pixels at the image centre, pixels per column, pixels per row.
    """
    h, _ = shape
    v0 = (h - 1) / 2.0
    c0, c1 = line
    q0, pu, pv = c0 + c1 * v0, 0.0, c1
    if roll is not None:
        pu = -c1 * math.tan(roll)
        q0 = c0 + c1 * v0                       # the line passes through the image centre
    elif opts.roll_strips > 1:
        strip = backend.strip_plane(handle, c1, shape, opts)
        if strip is not None:
            q0, pu = strip[0] - c1 * v0, strip[1]
    return q0, pu, pv
