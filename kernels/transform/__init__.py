"""Disparity transformation (DT, paper Eq. 1-3; BRIEF §5) as numba kernels.

``D_t = D_o - f(p, a, theta) + delta`` with the road model
``f = a0 + a1 (v cos(theta) - u sin(theta))``, ``u`` the column and ``v``
the row (0-based, origin top-left), ``theta`` the rig roll angle.

The project's reading of the algorithm, stage by stage:

1. **v-disparity.** ``hist[v, b]`` counts the valid pixels of row ``v``
   whose disparity falls in bin ``b = floor(d / bin_width)``; valid means
   finite, > 0 and < ``max_disparity`` (larger values are transformed but
   never fitted). Like the refits it visits every ``fit_stride``-th row and
   column; on the CPU the same pass keeps those valid samples compacted,
   and the strip votes and the refits read them (``cpu._sample``).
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
   Computed in float32 arithmetic, the output's type (the fits stay float64).

Degraded inputs never raise: too few valid pixels, no road line, a
singular fit, a flat model (``a1 < min_slope / 2``), an implausible roll
(> ``max_abs_roll``), a residual std above ``max_residual_std`` or a fit
holding under ``min_road_fraction`` of the valid pixels give
``status = "degraded: <reason>"``. When no model
can be fitted the DT falls back to the constant model ``f = mean valid
disparity`` (``coeffs = (mean, 0)``), so T-Disp stays defined.

A degraded fit given the rig's calibrated road model (``road=(a0, a1)``,
``kernels/transform/rig_road.py``) is rebuilt from that model instead:
T-Disp and road mask follow it, the status gains ``"; rig road model used"``
(still degraded) and ``DTResult.has_road`` is True.

Modules, by job:

- ``options.py``: :class:`DTOptions` (the parameters) and :class:`DTResult`;
- ``cpu.py``: the numba CPU kernels (stages 1-5) and ``CpuBackend``;
- ``cuda.py``: the numba.cuda kernels and ``CudaBackend`` (same interface);
- ``road_line.py``: the Hough road line and the coarse plane (stages 2-3);
- ``solver.py``: the closed form of Fan et al. and the truncated-std ratio;
- ``driver.py``: validation, :func:`transform_disparity`, :func:`v_disparity`
  and the annealed refit (stage 4);
- ``rig_road.py``: the rig-road fallback.

Importing this package imports neither numba nor a kernel: the public names
resolve on first use (``kernels/lazy.py``). Tested by
``tests/kernels/test_transform.py``, ``tests/kernels/test_transform_cuda.py``
and ``tests/kernels/test_transform_rig_road.py``.
"""

from __future__ import annotations

from kernels.lazy import lazy_exports

# public name -> submodule that defines it (resolved on first attribute access)
_LAZY: dict[str, str] = {
    "DTOptions": "kernels.transform.options",
    "DTResult": "kernels.transform.options",
    "transform_disparity": "kernels.transform.driver",
    "v_disparity": "kernels.transform.driver",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY)
