"""Vectorised numpy reference of the disparity transformation and the modalities.

Written from the algorithm descriptions in ``kernels/transform.py`` and
``kernels/modalities.py`` with whole-array numpy operations (bincount
histograms, boolean masks, full-array sums, ``np.gradient``-free explicit
shifts), independent of the numba and CUDA kernels. Used by the parity tests
and, as the baseline, by ``tools/bench_kernels.py``. Only the options
dataclass is shared with the production code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kernels.transform import DTOptions

__all__ = [
    "ReferenceDT",
    "closed_form",
    "elevation_ref",
    "fit_road_model",
    "hha_ref",
    "hough_line_ref",
    "normals_ref",
    "road_residual_std",
    "road_sums_ref",
    "strip_plane_ref",
    "strip_votes_ref",
    "transform_ref",
    "vdisparity_ref",
]


@dataclass
class ReferenceDT:
    """What :func:`transform_ref` returns (mirrors ``kernels.DTResult``)."""

    tdisp: np.ndarray
    roll: float
    coeffs: tuple[float, float]
    road_mask: np.ndarray
    inliers: int
    residual_std: float
    status: str
    line: tuple[float, float] | None
    iterations: int


def _valid(d: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.isfinite(d) & (d > 0)


def vdisparity_ref(d: np.ndarray, opts: DTOptions, stride: int = 1) -> np.ndarray:
    """(H, n_bins) int32 histogram of floor(d / bin_width) per row (valid, d < max).

    Only every ``stride``-th row and column is counted (other rows stay 0).
    """
    h, w = d.shape
    n_bins = opts.n_bins
    d64 = d.astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = _valid(d) & (d64 < opts.max_disparity)
    sampled = np.zeros((h, w), bool)
    sampled[::stride, ::stride] = True
    ok &= sampled
    rows = np.nonzero(ok)[0]
    bins = np.minimum(np.floor(d64[ok] * (1.0 / opts.bin_width)).astype(np.int64), n_bins - 1)
    hist = np.bincount(rows * n_bins + bins, minlength=h * n_bins)
    return hist.reshape(h, n_bins).astype(np.int32)


def _line_scores(v: np.ndarray, b: np.ndarray, w: np.ndarray, ks: np.ndarray,
                 slopes: np.ndarray, opts: DTOptions, rows: int) -> np.ndarray:
    """(len(ks), n_bins) slope-weighted window scores of the Hough accumulator."""
    n_bins = opts.n_bins
    win = opts.window_bins
    x = (b + 0.5)[None, :] + (slopes[ks] / opts.bin_width)[:, None] * (rows - 1 - v)[None, :]
    e = np.floor(x).astype(np.int64)
    inside = (e >= 0) & (e < n_bins)
    which = np.broadcast_to(np.arange(len(ks))[:, None], e.shape)
    weights = np.broadcast_to(w[None, :], e.shape)
    acc = np.bincount((which * n_bins + e)[inside], weights=weights[inside],
                      minlength=len(ks) * n_bins).reshape(len(ks), n_bins)
    acc = np.rint(acc).astype(np.int64)
    csum = np.concatenate([np.zeros((len(ks), 1), np.int64), np.cumsum(acc, axis=1)], axis=1)
    lo = np.clip(np.arange(n_bins) - win, 0, n_bins)
    hi = np.clip(np.arange(n_bins) + win + 1, 0, n_bins)
    return (csum[:, hi] - csum[:, lo]) * slopes[ks][:, None]


def hough_line_ref(hist: np.ndarray, opts: DTOptions) -> tuple[float, float] | None:
    """(c0, c1) of the road line d = c0 + c1 v, coarse-to-fine over the slope grid."""
    rows = hist.shape[0]
    v, b = np.nonzero(hist >= opts.min_cell_count)
    if v.size == 0:
        return None
    w = hist[v, b].astype(np.int64)
    slopes = np.geomspace(opts.min_slope, opts.max_slope, opts.n_slopes)
    coarse = np.arange(0, opts.n_slopes, opts.coarse_step)
    sc = _line_scores(v, b, w, coarse, slopes, opts, rows)
    k = int(coarse[np.argmax(sc) // opts.n_bins])
    fine = np.arange(max(0, k - opts.coarse_step + 1), min(opts.n_slopes, k + opts.coarse_step))
    sf = _line_scores(v, b, w, fine, slopes, opts, rows)
    j = int(np.argmax(sf))
    if sf.flat[j] <= 0:
        return None
    k, e = int(fine[j // opts.n_bins]), j % opts.n_bins
    c1 = float(slopes[k])
    return (e + 0.5) * opts.bin_width - c1 * (rows - 1), c1


def strip_votes_ref(d: np.ndarray, c1: float, opts: DTOptions, n_strips: int,
                    stride: int) -> np.ndarray:
    """(n_strips, n_bins) votes of every stride-th pixel for its bottom-row disparity bin."""
    h, w = d.shape
    vv, uu = np.mgrid[0:h:stride, 0:w:stride]
    sub = d[::stride, ::stride].astype(np.float64)
    with np.errstate(invalid="ignore"):
        ok = _valid(d[::stride, ::stride]) & (sub < opts.max_disparity)
    e = np.floor((np.where(ok, sub, 0.0) + c1 * (h - 1 - vv)) * (1.0 / opts.bin_width)
                 ).astype(np.int64)
    ok &= e < opts.n_bins
    strip = uu * n_strips // w
    flat = np.bincount((strip * opts.n_bins + e)[ok], minlength=n_strips * opts.n_bins)
    return flat.reshape(n_strips, opts.n_bins).astype(np.int64)


def strip_plane_ref(votes: np.ndarray, w: int, opts: DTOptions) -> tuple[float, float] | None:
    """(p_bottom, pu): weighted line through the strips' vote peaks (one rejection pass)."""
    k_strips, n_bins = votes.shape
    win = opts.window_bins
    kernel = np.ones(2 * win + 1, np.int64)
    scores = np.stack([np.convolve(row, kernel, mode="same") for row in votes])
    peaks = scores.argmax(axis=1)
    weight = scores[np.arange(k_strips), peaks].astype(np.float64)
    centre = np.empty(k_strips)
    for k, p in enumerate(peaks):
        bins = np.arange(max(p - win, 0), min(p + win + 1, n_bins))
        centre[k] = ((bins + 0.5) * votes[k, bins]).sum() / max(votes[k, bins].sum(), 1)
    centre *= opts.bin_width
    cols = np.arange(w)
    strip = cols * k_strips // w
    uc = np.array([cols[strip == k].mean() for k in range(k_strips)]) - (w - 1) / 2.0
    keep = weight >= 0.25 * weight.max() if weight.max() > 0 else np.zeros(k_strips, bool)
    fit = None
    for _ in range(2):
        if keep.sum() < 2:
            return None
        design = np.stack([np.ones(keep.sum()), uc[keep]], 1) * np.sqrt(weight[keep])[:, None]
        sol = np.linalg.lstsq(design, centre[keep] * np.sqrt(weight[keep]), rcond=None)[0]
        fit = (float(sol[0]), float(sol[1]))
        keep &= np.abs(centre - (sol[0] + sol[1] * uc)) <= 2 * opts.line_tolerance
    return fit


def road_sums_ref(d: np.ndarray, q0: float, pu: float, pv: float, tol: float,
                  max_d: float, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Ten sums (n, Su, Sv, Sd, Su2, Sv2, Sdu, Sdv, Suv, Sdd) and the selection mask.

    Centred coordinates; selection ``valid & d < max_d & |d - f| <= tol`` on
    every ``stride``-th row and column (the mask has the subsampled shape).
    """
    h, w = d.shape
    uc = np.arange(0, w, stride, dtype=np.float64)[None, :] - (w - 1) / 2.0
    vc = np.arange(0, h, stride, dtype=np.float64)[:, None] - (h - 1) / 2.0
    d = d[::stride, ::stride]
    d64 = d.astype(np.float64)
    with np.errstate(invalid="ignore"):
        r = d64 - ((q0 + pv * vc) + pu * uc)
        sel = _valid(d) & (d64 < max_d) & (np.abs(r) <= tol)
    uu = np.broadcast_to(uc, d.shape)[sel]
    vv = np.broadcast_to(vc, d.shape)[sel]
    dd = d64[sel]
    sums = np.array([dd.size, uu.sum(), vv.sum(), dd.sum(), (uu * uu).sum(), (vv * vv).sum(),
                     (dd * uu).sum(), (dd * vv).sum(), (uu * vv).sum(), (dd * dd).sum()],
                    dtype=np.float64)
    return sums, sel


def closed_form(sums: np.ndarray, roll: float | None = None
                ) -> tuple[float, float, float, float] | None:
    """theta by the T-ITS tangent formula of BRIEF §5, then a; None if singular.

    Uses ``theta = atan((A +- sqrt(A^2 + B^2 - C^2)) / (B - C))`` literally
    (the production code uses an atan2 form without the division), keeping
    the root that maximises d^T T (T^T T)^-1 T^T d.

    Returns:
        (theta, a0 centred, a1, E / n).
    """
    n, su, sv, sd, su2, sv2, sdu, sdv, suv, sdd = (float(x) for x in sums)
    if n < 3:
        return None

    def design(theta: float) -> tuple[float, float, float, float]:
        c, s = math.cos(theta), math.sin(theta)
        sw = c * sv - s * su
        sdw = c * sdv - s * sdu
        sww = c * c * sv2 - 2 * c * s * suv + s * s * su2
        return sw, sdw, sww, n * sww - sw * sw

    if roll is None:
        b0 = (sd**2 * (sv2 + su2) - 2 * sd * (sv * sdv + su * sdu) + n * (sdv**2 + sdu**2)) / 2
        b1 = (sd**2 * (sv2 - su2) + 2 * sd * (su * sdu - sv * sdv) + n * (sdv**2 - sdu**2)) / 2
        b2 = -(sd**2) * suv + sd * (sv * sdu + su * sdv) - n * sdv * sdu
        g0 = (n * sv2 + n * su2 - sv**2 - su**2) / 2
        g1 = (n * sv2 - n * su2 - sv**2 + su**2) / 2
        g2 = sv * su - n * suv
        big_a, big_b, big_c = b1 * g0 - b0 * g1, b0 * g2 - b2 * g0, b1 * g2 - b2 * g1
        root = math.sqrt(max(big_a**2 + big_b**2 - big_c**2, 0.0))
        best, theta = -math.inf, 0.0
        for sign in (1.0, -1.0):
            cand = math.atan((big_a + sign * root) / (big_b - big_c))
            sw, sdw, sww, det = design(cand)
            if det <= 0:
                continue
            gain = (sww * sd * sd - 2 * sw * sd * sdw + n * sdw * sdw) / det
            if gain > best:
                best, theta = gain, cand
        if best == -math.inf:
            return None
    else:
        theta = float(roll)
    sw, sdw, sww, det = design(theta)
    if not det > 1e-9 * n * n:
        return None
    a1 = (n * sdw - sw * sd) / det
    a0c = (sd - a1 * sw) / n
    energy = sdd - (sww * sd * sd - 2 * sw * sd * sdw + n * sdw * sdw) / det
    return theta, a0c, a1, max(energy, 0.0) / n


def _truncated_std(k: float) -> float:
    if k > 8.0:
        return 1.0
    phi = math.exp(-0.5 * k * k) / math.sqrt(2.0 * math.pi)
    return math.sqrt(max(1.0 - 2.0 * k * phi / math.erf(k / math.sqrt(2.0)), 1e-12))


def transform_ref(d: np.ndarray, opts: DTOptions | None = None,
                  roll: float | None = None) -> ReferenceDT:
    """The whole DT (stages 1-5 of ``kernels/transform.py``) in numpy."""
    opts = opts or DTOptions()
    d = np.asarray(d, dtype=np.float32)
    h, w = d.shape
    u0, v0 = (w - 1) / 2.0, (h - 1) / 2.0
    uc = np.arange(w, dtype=np.float64)[None, :] - u0
    vc = np.arange(h, dtype=np.float64)[:, None] - v0
    valid = _valid(d)
    max_d = opts.max_disparity

    def result(q0: float, pu: float, pv: float, theta: float, a1: float, sigma: float,
               n_in: int, status: str, line: tuple[float, float] | None, it: int
               ) -> ReferenceDT:
        with np.errstate(invalid="ignore"):
            r = d.astype(np.float64) - ((q0 + pv * vc) + pu * uc)
            tdisp = np.where(valid, np.maximum(r + opts.delta, opts.epsilon), 0.0)
            if math.isfinite(sigma):
                tol = min(max(opts.mask_sigma * sigma, opts.min_inlier_tolerance),
                          opts.max_inlier_tolerance)
                mask = valid & (d < max_d) & (np.abs(r) <= tol)
            else:
                mask = np.zeros(d.shape, bool)
        return ReferenceDT(tdisp.astype(np.float32), float(theta),
                           (q0 - pu * u0 - pv * v0, float(a1)), mask, n_in, sigma, status,
                           line, it)

    def fallback(reason: str, line: tuple[float, float] | None = None) -> ReferenceDT:
        mean = float(d[valid].astype(np.float64).mean()) if valid.any() else 0.0
        return result(mean, 0.0, 0.0, roll if roll is not None else 0.0, 0.0, math.nan, 0,
                      f"degraded: {reason}", line, 0)

    hist = vdisparity_ref(d, opts, opts.fit_stride)
    if hist.sum() * opts.fit_stride**2 < opts.min_pixels:
        return fallback("too few valid disparities")
    line = hough_line_ref(hist, opts)
    if line is None:
        return fallback("no road line")
    c0, c1 = line
    q0, pu, pv = c0 + c1 * v0, 0.0, c1
    if roll is not None:
        pu = -c1 * math.tan(roll)
    elif opts.roll_strips > 1:
        votes = strip_votes_ref(d, c1, opts, opts.roll_strips, opts.fit_stride)
        strip = strip_plane_ref(votes, w, opts)
        if strip is not None:
            q0, pu = strip[0] - c1 * v0, strip[1]
    tol, ratio, k_used = opts.line_tolerance, 1.0, math.inf
    fit = None
    theta = a1 = sigma = 0.0
    n_in = it_done = 0
    stride = opts.fit_stride

    def window(k: float, sigma: float) -> tuple[float, float]:
        tol = min(max(k * sigma, opts.min_inlier_tolerance), opts.max_inlier_tolerance)
        return tol, (_truncated_std(tol / sigma) if sigma > 0 else 1.0)

    for it in range(opts.refine_iterations + 1):
        sums, _ = road_sums_ref(d, q0, pu, pv, tol, max_d, stride)
        new = closed_form(sums, roll) if sums[0] * stride**2 >= opts.min_pixels else None
        if new is None:
            if fit is None:
                return fallback("singular road fit", line)
            break
        fit = new
        theta, q0_new, a1, msr = fit
        pu_new, pv_new = -a1 * math.sin(theta), a1 * math.cos(theta)
        moved = max(abs((q0_new - q0) + cu * (pu_new - pu) + cv * (pv_new - pv))
                    for cu in (-u0, u0) for cv in (-v0, v0))
        q0, pu, pv = q0_new, pu_new, pv_new
        n_in, it_done = int(sums[0]), it
        sigma = math.sqrt(msr) / ratio
        if it == opts.refine_iterations or (moved < opts.convergence
                                            and k_used == opts.inlier_sigma):
            break
        k_used = max(opts.inlier_sigma, opts.start_sigma - it * opts.sigma_step)
        tol, ratio = window(k_used, sigma)
    if stride > 1:
        tol, ratio = window(opts.inlier_sigma, sigma)
        sums, _ = road_sums_ref(d, q0, pu, pv, tol, max_d, 1)
        new = closed_form(sums, roll) if sums[0] >= opts.min_pixels else None
        if new is not None:
            theta, q0, a1, msr = new
            pu, pv = -a1 * math.sin(theta), a1 * math.cos(theta)
            n_in, sigma = int(sums[0]), math.sqrt(msr) / ratio
    status = "ok"
    if a1 < opts.min_slope / 2:
        status = "degraded: flat road model"
    elif roll is None and abs(theta) > opts.max_abs_roll:
        status = "degraded: implausible roll"
    elif sigma > opts.max_residual_std:
        status = "degraded: large residual"
    elif n_in < opts.min_road_fraction * hist.sum() * opts.fit_stride**2:
        status = "degraded: little road"
    return result(q0, pu, pv, theta, a1, sigma, n_in, status, line, it_done)


# ----------------------------------------------------------------------------- modalities


def normals_ref(disp: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(3, H, W) float32 SNE normals from disparity (see kernels/modalities.py)."""
    d = np.asarray(disp, np.float64)
    h, w = d.shape
    valid = _valid(disp)
    dv = np.where(valid, d, 0.0)
    pad = np.pad(dv, 1)
    okp = np.pad(valid, 1)

    def shifted(arr: np.ndarray, dy: int, dx: int) -> np.ndarray:
        return arr[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]

    def gradient(dy: int, dx: int) -> np.ndarray:
        fwd, bwd = shifted(okp, dy, dx), shifted(okp, -dy, -dx)
        pf, pb = shifted(pad, dy, dx), shifted(pad, -dy, -dx)
        return np.where(fwd & bwd, (pf - pb) / 2, np.where(fwd, pf - dv, np.where(bwd, dv - pb,
                                                                                   np.nan)))

    # inverse depth is d / (fx B); the common 1/(fx B) cancels in the direction
    nx = fx * gradient(0, 1)
    ny = fy * gradient(1, 0)
    uu = np.arange(w, dtype=np.float64)[None, :]
    vv = np.arange(h, dtype=np.float64)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(valid, 1.0 / dv, np.nan)           # depth up to the factor fx B
        x = (uu - cx) / fx * z
        y = (vv - cy) / fy * z
        zp, xp, yp = (np.pad(a, 1, constant_values=np.nan) for a in (z, x, y))
        acc = np.zeros((3, h, w))
        for dy, dx in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
            ddx = shifted(xp, dy, dx) - x
            ddy = shifted(yp, dy, dx) - y
            ddz = shifted(zp, dy, dx) - z
            nz = -(nx * ddx + ny * ddy) / ddz
            norm = np.sqrt(nx * nx + ny * ny + nz * nz)
            good = np.isfinite(nz) & (ddz != 0) & (norm > 0) & np.isfinite(norm)
            for c, comp in enumerate((nx, ny, nz)):
                acc[c] += np.where(good, comp / np.where(good, norm, 1.0), 0.0)
        norm = np.sqrt((acc * acc).sum(0))
        out = np.where(norm > 0, acc / np.where(norm > 0, norm, 1.0), 0.0)
        flat = valid & (norm == 0) & (nx == 0) & (ny == 0)
        out[2] = np.where(flat, -1.0, out[2])
        facing = out[0] * (uu - cx) / fx + out[1] * (vv - cy) / fy + out[2]
        out = np.where(facing > 0, -out, out)
        out = np.where(valid & np.isfinite(out).all(0), out, 0.0)
    return out.astype(np.float32)


def elevation_ref(disp: np.ndarray, plane: tuple[float, float, float], fx: float, fy: float,
                  cx: float, cy: float, baseline: float) -> np.ndarray:
    """(H, W) float32 height above the disparity plane d = p0 + pu u + pv v, metres."""
    p0, pu, pv = plane
    h, w = disp.shape
    m = np.array([pu, pv * fy / fx, (p0 + pu * cx + pv * cy) / fx])
    cam_h = baseline / np.linalg.norm(m)
    uu = np.arange(w, dtype=np.float64)[None, :]
    vv = np.arange(h, dtype=np.float64)[:, None]
    f = p0 + pu * uu + pv * vv
    d = disp.astype(np.float64)
    valid = _valid(disp)
    with np.errstate(divide="ignore", invalid="ignore"):
        e = np.where(valid, cam_h * (d - f) / d, 0.0)
    return e.astype(np.float32)


def hha_ref(disp: np.ndarray, normals: np.ndarray, plane: tuple[float, float, float],
            fx: float, fy: float, cx: float, cy: float, baseline: float) -> np.ndarray:
    """(3, H, W) float32 HHA: disparity, height (m), angle to gravity (rad)."""
    p0, pu, pv = plane
    m = np.array([pu, pv * fy / fx, (p0 + pu * cx + pv * cy) / fx])
    up = -m / np.linalg.norm(m)
    valid = _valid(disp)
    height = elevation_ref(disp, plane, fx, fy, cx, cy, baseline)
    cosang = np.clip(np.tensordot(up, normals.astype(np.float64), axes=1), -1.0, 1.0)
    has_n = np.any(normals != 0, axis=0)
    angle = np.where(valid & has_n, np.arccos(cosang), 0.0)
    return np.stack([np.where(valid, disp, 0.0), height, angle]).astype(np.float32)


def fit_road_model(d: np.ndarray, mask: np.ndarray) -> tuple[float, tuple[float, float]]:
    """Least-squares (theta, (a0, a1)) of the road model on the pixels of ``mask``.

    The closed form minimises E(theta) globally (its two stationary points
    are compared), so this is the exact least-squares fit on those pixels.
    """
    h, w = d.shape
    sel = mask & _valid(d)
    vv, uu = np.nonzero(sel)
    uc = uu - (w - 1) / 2.0
    vc = vv - (h - 1) / 2.0
    dd = d[sel].astype(np.float64)
    sums = np.array([dd.size, uc.sum(), vc.sum(), dd.sum(), (uc * uc).sum(), (vc * vc).sum(),
                     (dd * uc).sum(), (dd * vc).sum(), (uc * vc).sum(), (dd * dd).sum()])
    theta, a0c, a1, _ = closed_form(sums)
    a0 = a0c - a1 * ((h - 1) / 2.0 * math.cos(theta) - (w - 1) / 2.0 * math.sin(theta))
    return theta, (a0, a1)


def road_residual_std(d: np.ndarray, mask: np.ndarray, theta: float,
                      coeffs: tuple[float, float]) -> float:
    """Std of ``d - (a0 + a1 (v cos(theta) - u sin(theta)))`` over the valid pixels of mask."""
    h, w = d.shape
    vv, uu = np.mgrid[0:h, 0:w]
    model = coeffs[0] + coeffs[1] * (vv * math.cos(theta) - uu * math.sin(theta))
    sel = mask & _valid(d)
    return float((d.astype(np.float64) - model)[sel].std())
