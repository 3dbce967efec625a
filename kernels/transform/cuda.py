"""numba.cuda kernels of the DT and the normals, beside the CPU ones in ``cpu.py``.

Imported only when a CUDA device is used (``device="cuda"``, or ``"auto"``
with a GPU), so CPU-only boards never load ``numba.cuda`` kernels. Written to
numba's CUDA API (``numba.cuda``), which the ``numba-cuda`` package keeps
(``pip install 'dfm-edge[gpu]'`` brings it; numba's deprecated built-in CUDA
target and its simulator run the same code).

The whole DT stays on the device: the disparity is uploaded once per call (a
device array passed in is used as it is), and only scalars come back until
the T-Disp, which can stay on the device too (``output="device"``):

- ``vdisparity``: one thread per sampled pixel, ``cuda.atomic.add`` into the
  (H, n_bins) int32 histogram, and the valid-pixel count (one atomic per block);
- the road line (``cuda_line.py``): Hough voting, the coarse and fine picks
  and the strip plane on the device, the same results as the CPU;
- ``road_sums``: each thread sums 4 pixels of a row, then a shared-memory tree
  per block and one atomic per block and sum. The six geometric sums are
  integers (``2 uc``, ``2 vc`` are integers), so they are exact in int64 and
  equal to the CPU's; the four disparity sums are float64 (the products
  ``d * 2uc``, ``d * d`` of a float32 d are exact in float64; only their
  order of addition differs from the CPU, ~1e-16 relative);
- ``strip_votes``: the strips' bottom-row votes of the coarse roll;
- ``apply``: T-Disp and road mask per pixel, float32;
- ``normals``: the SNE estimator per pixel (``kernels/modalities.py``), in float32
  (no accumulation; written against cancellation, within ~1e-6 of the CPU's float64).

Precision (the project's reading of "float32 per pixel, float64 only where
needed"): the inlier test ``|d - f| <= tol`` of the sums and the bin of a
disparity are float64, one expression per pixel each, because the DT's
contract is to equal the CPU kernels (inlier sets, hence roll and T-Disp, to
the last bit): a float32 residual flips the membership of pixels within ~1e-6
px of the window edge. The T-Disp itself (``apply``) is float32 arithmetic
on both targets, the same operations as ``cpu._apply``, so the two agree bit
for bit and the GPU's float64 units (1/32 to 1/64 of float32 on Jetson) are
spared the per-pixel output. What an Orin pays for is kept small: no float64
shared-memory traffic for the six integer sums, four float64 sums per four
pixels instead of ten per pixel, integer atomics.
Kernels are compiled with ``cache=True`` (numba's on-disk cache; numba-cuda
caches CUDA kernels too).

:class:`CudaBackend` is the driver's backend interface (``driver.Backend``),
as ``cpu.CpuBackend`` is on the CPU. Tested by
``tests/kernels/test_transform_cuda.py`` with the CUDA simulator
(``NUMBA_ENABLE_CUDASIM=1``) on small frames.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import cuda, float32, float64, int32, int64

from kernels import jit as _jit  # noqa: F401  (numba cache set-up)
from kernels.transform import cuda_buffers as buffers
from kernels.transform import cuda_line
from kernels.transform.options import DTOptions

__all__ = ["CudaBackend", "apply", "device_strip_votes", "device_vdisparity", "normals",
           "road_sums", "strip_votes", "vdisparity"]

_BLOCK = (16, 16)
_THREADS = _BLOCK[0] * _BLOCK[1]
_PIX = 4          # pixels per thread in the road sums


def _grid(shape: tuple[int, int]) -> tuple[int, int]:
    h, w = shape
    return (w + _BLOCK[0] - 1) // _BLOCK[0], (h + _BLOCK[1] - 1) // _BLOCK[1]


@cuda.jit(cache=True)
def _k_vdisparity(disp, inv_bin, n_bins, max_d, stride, hist, count):  # noqa: ANN001
    """Histogram of every stride-th pixel; ``count[0]`` += valid pixels (one atomic a block)."""
    block = cuda.shared.array(1, int32)
    j, i = cuda.grid(2)
    first = cuda.threadIdx.x == 0 and cuda.threadIdx.y == 0
    if first:
        block[0] = 0
    cuda.syncthreads()
    u, v = j * stride, i * stride
    h, w = disp.shape
    if v < h and u < w:
        d = float64(disp[v, u])
        if d > 0.0 and d < max_d:
            b = int32(d * inv_bin)
            if b >= n_bins:
                b = n_bins - 1
            cuda.atomic.add(hist, (v, b), 1)
            cuda.atomic.add(block, 0, 1)
    cuda.syncthreads()
    if first and block[0] > 0:
        cuda.atomic.add(count, 0, int64(block[0]))


@cuda.jit(cache=True)
def _k_strip_votes(disp, c1, inv_bin, n_bins, max_d, n_strips, stride, acc):  # noqa: ANN001
    j, i = cuda.grid(2)
    u, v = j * stride, i * stride
    h, w = disp.shape
    if v < h and u < w:
        d = float64(disp[v, u])
        if d > 0.0 and d < max_d:
            e = int32(math.floor((d + c1 * (h - 1 - v)) * inv_bin))
            if e < n_bins:
                cuda.atomic.add(acc, (u * n_strips // w, e), 1)


@cuda.jit(cache=True)
def _k_road_sums(disp, q0, pu, pv, tol, max_d, stride, isums, fsums):  # noqa: ANN001
    """Road sums of the pixels within ``tol`` of the plane; see the module docstring.

    ``isums`` (6,) int64 += n, S(2uc), S(2vc), S(4uc^2), S(4vc^2), S(4uc vc);
    ``fsums`` (4,) float64 += Sd, Sd(2uc), Sd(2vc), Sdd. Thread (tx, ty) sums the
    sampled columns ``(4 * gx + t) * stride``, t = 0..3, of sampled row ``gy``.
    """
    ish = cuda.shared.array((6, _THREADS), int64)
    fsh = cuda.shared.array((4, _THREADS), float64)
    gx, gy = cuda.grid(2)
    tid = cuda.threadIdx.y * cuda.blockDim.x + cuda.threadIdx.x
    h, w = disp.shape
    n = int64(0)                                 # this thread's sums, in registers
    su = int64(0)
    sv = int64(0)
    suu = int64(0)
    svv = int64(0)
    suv = int64(0)
    sd = 0.0
    sdu = 0.0
    sdv = 0.0
    sdd = 0.0
    v = gy * stride
    if v < h:
        iv = 2 * v - (h - 1)                     # 2 vc, an integer
        base = q0 + pv * (iv * 0.5)
        for t in range(_PIX):
            u = (gx * _PIX + t) * stride
            if u < w:
                d = float64(disp[v, u])
                iu = 2 * u - (w - 1)             # 2 uc
                r = d - (base + pu * (iu * 0.5))
                if d > 0.0 and d < max_d and abs(r) <= tol:
                    n += 1
                    su += iu
                    sv += iv
                    suu += iu * iu
                    svv += iv * iv
                    suv += iu * iv
                    sd += d
                    sdu += d * iu
                    sdv += d * iv
                    sdd += d * d
    ish[0, tid] = n
    ish[1, tid] = su
    ish[2, tid] = sv
    ish[3, tid] = suu
    ish[4, tid] = svv
    ish[5, tid] = suv
    fsh[0, tid] = sd
    fsh[1, tid] = sdu
    fsh[2, tid] = sdv
    fsh[3, tid] = sdd
    cuda.syncthreads()
    half = _THREADS // 2
    while half > 0:
        if tid < half:
            for k in range(6):
                ish[k, tid] += ish[k, tid + half]
            for k in range(4):
                fsh[k, tid] += fsh[k, tid + half]
        cuda.syncthreads()
        half //= 2
    if tid == 0 and ish[0, 0] > 0:
        for k in range(6):
            cuda.atomic.add(isums, k, ish[k, 0])
        for k in range(4):
            cuda.atomic.add(fsums, k, fsh[k, 0])


@cuda.jit(cache=True)
def _k_apply(disp, q0, pu, pv, delta, eps, tol, max_d, out, mask):  # noqa: ANN001
    """``cpu._apply``'s float32 operations (``q0``..``max_d`` float64 scalars)."""
    u, v = cuda.grid(2)
    h, w = disp.shape
    if v < h and u < w:
        d = disp[v, u]
        t = float32(0.0)
        m = False
        if d > float32(0.0) and d < float32(math.inf):
            row = float32(q0 + pv * (v - (h - 1) / 2.0))
            column = float32(pu * (u - (w - 1) / 2.0))
            r = d - (row + column)
            t = r + float32(delta)
            if not t > float32(eps):
                t = float32(eps)
            m = d < float32(max_d) and abs(r) <= float32(tol)
        out[v, u] = t
        mask[v, u] = m


@cuda.jit(cache=True)
def _k_normals(disp, fx, fy, cx, cy, out):  # noqa: ANN001
    """SNE normals in float32 (``fx``..``cy`` float32); see ``modalities._normals``.

    Rewritten against cancellation, not against the CPU's algebra: the inverse-depth
    step to a neighbour is ``(d - dn) / (d dn)`` (not ``1/dn - 1/d``) and the point
    step ``(du / fx) zn + xr dz`` (not ``xn - x``), so float32 keeps ~1e-6 relative
    accuracy where the CPU's float64 form would lose digits. Neighbour helpers are
    inlined (no float64 anywhere; checked on the PTX).
    """
    u, v = cuda.grid(2)
    h, w = disp.shape
    if v >= h or u >= w:
        return
    zero = float32(0.0)
    one = float32(1.0)
    inf = float32(math.inf)
    out[0, v, u] = zero
    out[1, v, u] = zero
    out[2, v, u] = zero
    d = disp[v, u]
    if not (d > zero and d < inf):
        return
    grads = cuda.local.array(2, float32)
    for axis in range(2):
        if axis == 0:
            prev = disp[v, u - 1] if u > 0 else zero
            nxt = disp[v, u + 1] if u + 1 < w else zero
        else:
            prev = disp[v - 1, u] if v > 0 else zero
            nxt = disp[v + 1, u] if v + 1 < h else zero
        pv = prev > zero and prev < inf
        nv = nxt > zero and nxt < inf
        if pv and nv:
            grads[axis] = (nxt - prev) * float32(0.5)
        elif nv:
            grads[axis] = nxt - d
        elif pv:
            grads[axis] = d - prev
        else:
            return
    nx = fx * grads[0]
    ny = fy * grads[1]
    xr = (float32(u) - cx) / fx
    yr = (float32(v) - cy) / fy
    sxy = zero          # as the CPU kernel: candidates scaled by dz, one sqrt + one division
    az = zero
    nxy2 = nx * nx + ny * ny
    for dy in range(-1, 2):
        vv = v + dy
        if vv < 0 or vv >= h:
            continue
        for dx in range(-1, 2):
            uu = u + dx
            if (dx == 0 and dy == 0) or uu < 0 or uu >= w:
                continue
            dn = disp[vv, uu]
            if not (dn > zero and dn < inf):
                continue
            ddz = (d - dn) / (d * dn)
            if ddz == zero:
                continue
            zn = one / dn
            q = nx * (float32(dx) / fx * zn + xr * ddz) + ny * (float32(dy) / fy * zn + yr * ddz)
            norm = math.sqrt(nxy2 * ddz * ddz + q * q)
            if norm > zero and norm < inf:
                inv = one / norm
                sxy += abs(ddz) * inv
                if ddz > zero:
                    az -= q * inv
                else:
                    az += q * inv
    ax = nx * sxy
    ay = ny * sxy
    norm = math.sqrt(ax * ax + ay * ay + az * az)
    if norm > zero:
        ax /= norm
        ay /= norm
        az /= norm
    elif nx == zero and ny == zero:
        az = -one
    else:
        return
    if ax * xr + ay * yr + az > zero:
        ax = -ax
        ay = -ay
        az = -az
    out[0, v, u] = ax
    out[1, v, u] = ay
    out[2, v, u] = az


# ----------------------------------------------------------------------------- host wrappers


@cuda.jit(cache=True)
def _k_sums_out(isums, fsums, out):  # noqa: ANN001
    """The (10,) road sums in ``cpu._road_sums``' order from the integer and float parts."""
    if cuda.grid(1) == 0:
        out[0] = float64(isums[0])
        out[1] = float64(isums[1]) / 2
        out[2] = float64(isums[2]) / 2
        out[3] = fsums[0]
        out[4] = float64(isums[3]) / 4
        out[5] = float64(isums[4]) / 4
        out[6] = fsums[1] / 2
        out[7] = fsums[2] / 2
        out[8] = float64(isums[5]) / 4
        out[9] = fsums[3]


def _to_device(disp: Any) -> Any:
    """Upload a host array once; a device array (CUDA array interface) passes through."""
    if hasattr(disp, "copy_to_host"):
        return disp
    if hasattr(disp, "__cuda_array_interface__"):
        return cuda.as_cuda_array(disp)
    return cuda.to_device(np.ascontiguousarray(disp))


def _sampled_grid(shape: tuple[int, int], stride: int) -> tuple[int, int]:
    h, w = shape
    return _grid(((h + stride - 1) // stride, (w + stride - 1) // stride))


def device_vdisparity(disp: Any, inv_bin: float, n_bins: int, max_d: float,
                      stride: int) -> tuple[Any, Any]:
    """(H, n_bins) int32 device histogram and a (1,) int64 device count of valid samples."""
    d = _to_device(disp)
    h, _ = d.shape
    hist = buffers.zeros("hist", (h, n_bins), np.int32)
    count = buffers.zeros("count", (1,), np.int64)
    _k_vdisparity[_sampled_grid(d.shape, stride), _BLOCK](
        d, float(inv_bin), int(n_bins), float(max_d), int(stride), hist, count)
    return hist, count


def vdisparity(disp: np.ndarray, inv_bin: float, n_bins: int, max_d: float,
               stride: int) -> np.ndarray:
    """(H, n_bins) int32 v-disparity histogram on the host (see ``cpu._vdisparity``)."""
    return device_vdisparity(disp, inv_bin, n_bins, max_d, stride)[0].copy_to_host()


def road_sums(disp: Any, q0: float, pu: float, pv: float, tol: float, max_d: float,
              stride: int) -> np.ndarray:
    """(10,) float64 road sums (see ``cpu._road_sums``): 80 bytes come back."""
    d = _to_device(disp)
    isums = buffers.zeros("isums", (6,), np.int64)
    fsums = buffers.zeros("fsums", (4,), np.float64)
    out = buffers.buffer("sums", (10,), np.float64)
    h, w = d.shape
    sampled = ((h + stride - 1) // stride, ((w + stride - 1) // stride + _PIX - 1) // _PIX)
    _k_road_sums[_grid(sampled), _BLOCK](d, float(q0), float(pu), float(pv), float(tol),
                                         float(max_d), int(stride), isums, fsums)
    _k_sums_out[1, 1](isums, fsums, out)
    return out.copy_to_host()


def device_strip_votes(disp: Any, c1: float, inv_bin: float, n_bins: int, max_d: float,
                       n_strips: int, stride: int) -> Any:
    """(n_strips, n_bins) int32 device votes per strip (see ``cpu._strip_votes``)."""
    d = _to_device(disp)
    acc = buffers.zeros("strips", (n_strips, n_bins), np.int32)
    _k_strip_votes[_sampled_grid(d.shape, stride), _BLOCK](
        d, float(c1), float(inv_bin), int(n_bins), float(max_d), int(n_strips), int(stride),
        acc)
    return acc


def strip_votes(disp: np.ndarray, c1: float, inv_bin: float, n_bins: int, max_d: float,
                n_strips: int, stride: int) -> np.ndarray:
    """(n_strips, n_bins) int64 bottom-row votes per strip on the host."""
    return device_strip_votes(disp, c1, inv_bin, n_bins, max_d, n_strips,
                              stride).copy_to_host().astype(np.int64)


def apply(disp: Any, q0: float, pu: float, pv: float, delta: float, eps: float,
          tol: float, max_d: float, *, host: bool = True) -> tuple[Any, Any]:
    """T-Disp (H, W) float32 and road mask (H, W) bool (see ``cpu._apply``).

    ``host=False`` returns the two device arrays (CUDA array interface), no copy.
    """
    d = _to_device(disp)
    alloc = cuda.device_array if not host else (
        lambda shape, dtype: buffers.buffer(f"apply_{np.dtype(dtype).str}", shape, dtype))
    out = alloc(d.shape, np.float32)
    mask = alloc(d.shape, np.bool_)
    _k_apply[_grid(d.shape), _BLOCK](d, float(q0), float(pu), float(pv), float(delta),
                                     float(eps), float(tol), float(max_d), out, mask)
    if not host:
        return out, mask
    return out.copy_to_host(), mask.copy_to_host()


def normals(disp: Any, fx: float, fy: float, cx: float, cy: float, *,
            host: bool = True) -> Any:
    """(3, H, W) float32 SNE normals (see ``modalities._normals``); a device array with
    ``host=False``."""
    d = _to_device(disp)
    out = cuda.device_array((3,) + tuple(d.shape), np.float32)
    _k_normals[_grid(d.shape), _BLOCK](d, np.float32(fx), np.float32(fy), np.float32(cx),
                                       np.float32(cy), out)
    return out if not host else out.copy_to_host()


class CudaBackend:
    """The DT driver's backend on the GPU: the frame is uploaded once per call and only
    scalars come back until ``apply``."""

    name = "cuda"
    prepare = staticmethod(_to_device)
    road_sums = staticmethod(road_sums)
    apply = staticmethod(apply)
    strip_votes = staticmethod(strip_votes)

    @staticmethod
    def to_host(handle: Any) -> np.ndarray:
        return handle.copy_to_host()

    @staticmethod
    def road_line(handle: Any, opts: DTOptions) -> tuple[int, tuple[float, float] | None]:
        """(valid samples, road line or None), the line searched on the device."""
        stride = opts.fit_stride
        hist, count = device_vdisparity(handle, 1.0 / opts.bin_width, opts.n_bins,
                                        opts.max_disparity, stride)
        n = int(count.copy_to_host()[0])
        if n * stride * stride < opts.min_pixels:
            return n, None
        if opts.n_bins > cuda_line.MAX_BINS:       # beyond the shared accumulator: host
            from kernels.transform.road_line import _hough_line

            return n, _hough_line(hist.copy_to_host(), opts)
        return n, cuda_line.device_line(hist, opts)

    @staticmethod
    def strip_plane(handle: Any, c1: float, shape: tuple[int, int], opts: DTOptions
                    ) -> tuple[float, float] | None:
        """(p_bottom, pu) of the strips' votes, computed on the device."""
        acc = device_strip_votes(handle, c1, 1.0 / opts.bin_width, opts.n_bins,
                                 opts.max_disparity, opts.roll_strips, opts.fit_stride)
        if opts.roll_strips > cuda_line.MAX_STRIPS or 2 * opts.window_bins + 1 > 128:
            from kernels.transform.road_line import _strip_plane

            return _strip_plane(acc.copy_to_host().astype(np.int64), c1, shape, opts)
        return cuda_line.device_strip_plane(acc, shape, opts)
