"""The numba CPU kernels of the second modalities (``kernels/modalities.py``).

``_normals`` (SNE surface normals, one fused float32 pass), ``_elevation``
and ``_hha`` (height; HHA in one pass) and the small helpers
``_reciprocal_scaled`` and ``_sanitize``. Their public
wrappers, which validate shapes and dtypes, and the interpretations of the
paper are in ``kernels/modalities.py``; the CUDA normals are
``kernels/transform/cuda.py``'s ``_k_normals`` (the same float32 algebra up
to a positive per-neighbour scale, see :func:`_normals`).

Every kernel is written so that LLVM vectorises its inner loop over the
columns: no early exits, selects instead of branches, ``error_model="numpy"``
(numba's default Python error model adds a ZeroDivisionError branch to every
float division, which keeps the loop scalar). All serial, like the DT's
kernels (``kernels/transform/cpu.py``): vectorised, the normals take
0.5-0.7 ms and HHA 0.2 ms at 320x480 on one core, while a ``parallel=True``
region on this 2-core machine shared with other work cost 4-12 ms per call
(measured with ``tools/bench_kernels.py``, AMD EPYC, load ~3).

Tested by ``tests/kernels/test_modalities.py`` against the numpy reference
``tests/helpers/dt_reference.py`` (``normals_ref``, ``elevation_ref``,
``hha_ref``), by ``tests/kernels/test_transform_cuda.py`` (CPU vs CUDA
normals) and ``tests/kernels/test_precompile.py`` (cache loading).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# importing kernels.jit applies DFM_EDGE_NUMBA_CACHE to numba's config; it only has to
# run before the @njit decorators below (numba binds each kernel's cache there)
from kernels import jit as _jit  # noqa: F401

__all__: list[str] = []     # private to kernels.modalities

@njit(cache=True, error_model="numpy")
def _reciprocal_scaled(values: np.ndarray, scale: float) -> np.ndarray:
    """(H, W) float32 ``scale / x`` where x is finite and > 0, else 0."""
    h, w = values.shape
    out = np.empty((h, w), np.float32)
    for v in range(h):
        for u in range(w):
            x = np.float64(values[v, u])
            out[v, u] = scale / x if x > 0.0 and x < np.inf else 0.0
    return out


@njit(cache=True)
def _sanitize(values: np.ndarray) -> np.ndarray:
    """(H, W) float32 copy with invalid values (0, NaN, inf, negative) set to 0."""
    h, w = values.shape
    out = np.empty((h, w), np.float32)
    zero = np.float32(0.0)
    for v in range(h):
        for u in range(w):
            x = values[v, u]
            out[v, u] = x if x > zero and x < np.inf else zero
    return out


@njit(cache=True)
def _padded(disp: np.ndarray) -> np.ndarray:
    """(H + 2, W + 2) float32: the sanitised disparity inside a border of zeros (invalid)."""
    h, w = disp.shape
    zero = np.float32(0.0)
    pad = np.zeros((h + 2, w + 2), np.float32)
    for v in range(h):
        for u in range(w):
            x = disp[v, u]
            pad[v + 1, u + 1] = x if x > zero and x < np.inf else zero
    return pad


@njit(inline="always")
def _gradient(d: np.float32, prev: np.float32, nxt: np.float32) -> tuple:
    """(central difference, one-sided at an invalid neighbour, ok); float32, 0 = invalid."""
    zero = np.float32(0.0)
    pv = prev > zero
    nv = nxt > zero
    g = (nxt - prev) * np.float32(0.5) if pv and nv else (nxt - d if nv else d - prev)
    return g, pv or nv


@njit(inline="always")
def _candidate(d: np.float32, dn: np.float32, s: np.float32, t: np.float32,
               nxy2: np.float32) -> tuple:
    """One neighbour's unit-normal candidate, scaled by ``|dZ|``: (x/y factor, z part).

    With ``e = d - dn`` the step to the neighbour is ``dZ = e / (d dn)``,
    ``dX = (xr e + d du / fx) / (d dn)``, ``dY = (yr e + d dv / fy) / (d dn)``
    (up to the common ``fx B``). The candidate ``(nx, ny, nz)`` with
    ``nz = -(nx dX + ny dY) / dZ`` does not change when every step is scaled
    by ``d dn > 0``, so with ``q = e s + d t`` (``s = nx xr + ny yr``,
    ``t = nx du / fx + ny dv / fy``) its normalised form, times ``|dZ|``, is
    ``(nx |e|, ny |e|, -q sign(e)) / sqrt(nxy2 e^2 + q^2)``. ``e`` is exact in
    float32 for nearby disparities (Sterbenz): no cancellation.
    """
    zero = np.float32(0.0)
    e = d - dn
    q = e * s + d * t
    norm = math.sqrt(nxy2 * e * e + q * q)
    good = dn > zero and e != zero and norm > zero and norm < np.inf
    inv = np.float32(1.0) / norm
    a = abs(e) * inv
    b = (q if e > zero else -q) * inv
    if not good:
        a = zero
        b = zero
    return a, b


@njit(inline="always")
def _neighbours(pad: np.ndarray, r: int, c: int, d: np.float32, s: np.float32,
                tx: np.float32, ty: np.float32, nxy2: np.float32) -> tuple:
    """The 8 neighbours' candidates of padded pixel (r, c) summed: (x/y factor, z).

    ``tx = nx / fx``, ``ty = ny / fy``: neighbour (du, dv) has ``t = du tx + dv ty``
    (:func:`_candidate`); the z parts enter with a minus (``nz = -q / dZ``).
    """
    # written out: a loop over the offsets stays a loop and the column loop scalar (15x)
    a0, b0 = _candidate(d, pad[r - 1, c - 1], s, -tx - ty, nxy2)
    a1, b1 = _candidate(d, pad[r - 1, c], s, -ty, nxy2)
    a2, b2 = _candidate(d, pad[r - 1, c + 1], s, tx - ty, nxy2)
    a3, b3 = _candidate(d, pad[r, c - 1], s, -tx, nxy2)
    a4, b4 = _candidate(d, pad[r, c + 1], s, tx, nxy2)
    a5, b5 = _candidate(d, pad[r + 1, c - 1], s, ty - tx, nxy2)
    a6, b6 = _candidate(d, pad[r + 1, c], s, ty, nxy2)
    a7, b7 = _candidate(d, pad[r + 1, c + 1], s, tx + ty, nxy2)
    sxy = ((((((a0 + a1) + a2) + a3) + a4) + a5) + a6) + a7
    az = -b0 - b1 - b2 - b3 - b4 - b5 - b6 - b7
    return sxy, az


@njit(cache=True, error_model="numpy")
def _normals(disp: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(3, H, W) float32 SNE normals (see ``kernels/modalities.py``) in one fused pass.

    Per pixel: the inverse-depth gradients (``nx = fx d(rho)/du``,
    ``ny = fy d(rho)/dv``, central differences, one-sided at an invalid
    neighbour), the 8 neighbours' candidates (:func:`_candidate`), their
    sum normalised, fronto-parallel ``(0, 0, -1)`` and the orientation
    towards the camera. All float32 (the CUDA kernel's precision); serial
    (see the module docstring). The disparity is first
    copied inside a one-pixel border of zeros (:func:`_padded`) so the
    column loop needs no bounds checks and vectorises.

    Args:
        disp: (H, W) float32 disparity, pixels; 0/NaN/inf/negative invalid.
        fx, fy, cx, cy: intrinsics, pixels.

    Returns:
        (3, H, W) float32 unit normals; 0 on invalid pixels and where no
        neighbour helps.
    """
    h, w = disp.shape
    pad = _padded(disp)
    fx32, fy32 = np.float32(fx), np.float32(fy)
    ifx, ify = np.float32(1.0 / fx), np.float32(1.0 / fy)
    xr = np.empty(w, np.float32)
    for u in range(w):
        xr[u] = np.float32((u - cx) / fx)
    out = np.empty((3, h, w), np.float32)
    zero, one = np.float32(0.0), np.float32(1.0)
    for v in range(h):
        yr = np.float32((v - cy) / fy)
        r = v + 1
        for u in range(w):
            c = u + 1
            d = pad[r, c]
            gx, okx = _gradient(d, pad[r, c - 1], pad[r, c + 1])
            gy, oky = _gradient(d, pad[r - 1, c], pad[r + 1, c])
            nx = fx32 * gx
            ny = fy32 * gy
            s = nx * xr[u] + ny * yr
            nxy2 = nx * nx + ny * ny
            sxy, az = _neighbours(pad, r, c, d, s, nx * ifx, ny * ify, nxy2)
            ax = nx * sxy
            ay = ny * sxy
            n2 = ax * ax + ay * ay + az * az
            flat = n2 == zero and nx == zero and ny == zero     # fronto-parallel
            keep = d > zero and okx and oky and (n2 > zero or flat)
            inv = one / math.sqrt(n2) if n2 > zero else zero
            ax *= inv
            ay *= inv
            az = -one if flat else az * inv
            sign = -one if ax * xr[u] + ay * yr + az > zero else one
            out[0, v, u] = sign * ax if keep else zero
            out[1, v, u] = sign * ay if keep else zero
            out[2, v, u] = sign * az if keep else zero
    return out


@njit(inline="always")
def _height(d: float, f: float, cam_h: float) -> float:
    """``cam_h (d - f) / d`` metres on a valid disparity d (float64), else 0."""
    return cam_h * (d - f) / d if d > 0.0 and d < np.inf else 0.0


@njit(cache=True, error_model="numpy")
def _elevation(disp: np.ndarray, p0: float, pu: float, pv: float, cam_h: float) -> np.ndarray:
    """(H, W) float32 ``cam_h (d - f) / d`` on valid pixels, 0 elsewhere (float64 math).

    ``f = p0 + pv v + pu u`` is the DT's disparity plane, ``cam_h`` the camera
    height, metres.
    """
    h, w = disp.shape
    out = np.empty((h, w), np.float32)
    for v in range(h):
        base = p0 + pv * v
        for u in range(w):
            out[v, u] = _height(np.float64(disp[v, u]), base + pu * u, cam_h)
    return out


@njit(inline="always")
def _acos(x: float) -> float:
    """acos of x in [-1, 1] by Abramowitz & Stegun 4.4.46 (|error| <= 2e-8 rad), float64.

    A polynomial and a square root, so the loop that calls it vectorises
    (numba's ``math.acos`` is a scalar libm call).
    """
    a = abs(x)
    p = (((((((-0.0012624911 * a + 0.0066700901) * a - 0.0170881256) * a + 0.0308918810) * a
            - 0.0501743046) * a + 0.0889789874) * a - 0.2145988016) * a + 1.5707963050)
    r = math.sqrt(1.0 - a) * p
    return r if x >= 0.0 else math.pi - r


@njit(cache=True, error_model="numpy")
def _hha(disp: np.ndarray, normals: np.ndarray, p0: float, pu: float, pv: float,
         cam_h: float, ux: float, uy: float, uz: float) -> np.ndarray:
    """(3, H, W) float32 HHA in one pass (see ``kernels/modalities.py``).

    Channel 0 the sanitised disparity (pixels), 1 the height ``cam_h (d - f)
    / d`` above the plane ``f = p0 + pu u + pv v`` (metres, float64 as
    :func:`_elevation`), 2 ``acos(clip(n . up))`` (radians; the dot product
    in float64 as the reference, :func:`_acos`) where the pixel is valid and
    has a normal (not all zero), else 0.

    Args:
        disp: (H, W) float32 disparity, pixels.
        normals: (3, H, W) float32 unit normals.
        p0, pu, pv: the DT's disparity plane (pixels, pixels per column / row).
        cam_h: camera height above it, metres (0 when the DT has no plane).
        ux, uy, uz: the ground's unit upward normal, camera coordinates.
    """
    h, w = disp.shape
    out = np.empty((3, h, w), np.float32)
    # two loops per row: each stores to few enough arrays for LLVM's runtime alias
    # checks (8 at most), so both vectorise; one loop over all three channels stays scalar
    for v in range(h):
        base = p0 + pv * v
        for u in range(w):
            d = np.float64(disp[v, u])
            out[0, v, u] = d if d > 0.0 and d < np.inf else 0.0
            out[1, v, u] = _height(d, base + pu * u, cam_h)
        for u in range(w):
            d = np.float64(disp[v, u])
            nx = np.float64(normals[0, v, u])
            ny = np.float64(normals[1, v, u])
            nz = np.float64(normals[2, v, u])
            c = min(1.0, max(-1.0, nx * ux + ny * uy + nz * uz))
            has_n = nx != 0.0 or ny != 0.0 or nz != 0.0
            out[2, v, u] = _acos(c) if d > 0.0 and d < np.inf and has_n else 0.0
    return out
