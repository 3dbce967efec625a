"""The dynamic channel-wise convolution: ``torch.ops.dfm.dynamic_channelwise_conv``.

Stage 1 of the dynamic fusion module (paper Sec. IV, "channel-wise
convolution ... still spatially variant"): every pixel of every channel of
the RGB feature is convolved with its own K x K kernel, generated from the
other modality. The same op, with kernels built from depth similarities,
is the depth-aware depthwise convolution of setup F.

The contract every backend follows (torch op here, the ONNX node
``dfm::DynamicChannelwiseConv`` in ``export/dynamic_channelwise.py``, the
native ONNX Runtime kernel in ``kernels/csrc/dynamic_channelwise_conv.cc``):

- ``x``: (N, C, H, W); ``w``: (N, G*K*K, H, W) with C divisible by G
  (G = C is the paper's per-channel case; G < C shares one kernel across
  C/G consecutive channels). Layout of ``w``: group-major, then tap-major:
  channel ``g*K*K + i*K + j`` holds tap (i, j) of group g.
- r = (K-1)/2, zero padding r*dilation ("same" size); channel c uses
  group g = c // (C/G);
- ``out[n,c,h,w] = sum_{i,j} x[n, c, h+(i-r)d, w+(j-r)d] * w[n, g*K*K+i*K+j, h, w]``.

The CPU/CUDA implementation is shifted-slice accumulation: for each of the
K*K taps one fused multiply-add (``addcmul_``) of the in-range window of x
with the tap's kernel plane, broadcast over the C/G channels of a group. No
padded copy and no (N, C*K*K, H, W) im2col buffer is ever materialised,
which is what makes it several times faster than ``F.unfold``. The backward
pass uses the same shifted windows. This module imports torch; ``kernels``
imports it only when :func:`dynamic_channelwise_conv` is first used.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["DFM_OP_VERSION", "check_dynamic_channelwise_args", "dynamic_channelwise_conv"]

#: Version of the op contract; written into model metadata (``dfm_op_version``)
#: and the ONNX node's domain version.
DFM_OP_VERSION = 1


def check_dynamic_channelwise_args(
    x_shape: tuple[int, ...], w_shape: tuple[int, ...], kernel_size: int, dilation: int
) -> int:
    """Validate shapes and attributes of the op; return the group count G.

    Raises:
        ValueError: naming the offending shape or attribute.
    """
    if kernel_size < 1 or kernel_size % 2 == 0:
        raise ValueError(f"dynamic_channelwise_conv: kernel_size must be odd and >= 1, "
                         f"got {kernel_size}")
    if dilation < 1:
        raise ValueError(f"dynamic_channelwise_conv: dilation must be >= 1, got {dilation}")
    if len(x_shape) != 4 or len(w_shape) != 4:
        raise ValueError(f"dynamic_channelwise_conv: x and w must be 4-D (N, C, H, W), got "
                         f"x {tuple(x_shape)} and w {tuple(w_shape)}")
    n, c, h, wd = x_shape
    taps = kernel_size * kernel_size
    if w_shape[1] % taps != 0 or w_shape[1] == 0:
        raise ValueError(f"dynamic_channelwise_conv: w has {w_shape[1]} channels, not a "
                         f"positive multiple of kernel_size**2 = {taps}")
    groups = w_shape[1] // taps
    if c % groups != 0:
        raise ValueError(f"dynamic_channelwise_conv: x has {c} channels, not divisible by "
                         f"the {groups} kernel groups of w")
    if (w_shape[0], w_shape[2], w_shape[3]) != (n, h, wd):
        raise ValueError(f"dynamic_channelwise_conv: w {tuple(w_shape)} must match x "
                         f"{tuple(x_shape)} in N, H and W")
    return groups


def _windows(h: int, w: int, kernel_size: int, dilation: int):
    """Yield (tap, out_rows, out_cols, in_rows, in_cols) for every tap with overlap.

    ``out_*`` are the output slices whose source pixel ``p + offset`` is
    inside the image, ``in_*`` the matching source slices.
    """
    r = (kernel_size - 1) // 2
    for i in range(kernel_size):
        dy = (i - r) * dilation
        y0, y1 = max(0, -dy), min(h, h - dy)
        if y0 >= y1:
            continue
        for j in range(kernel_size):
            dx = (j - r) * dilation
            x0, x1 = max(0, -dx), min(w, w - dx)
            if x0 >= x1:
                continue
            yield (i * kernel_size + j, slice(y0, y1), slice(x0, x1),
                   slice(y0 + dy, y1 + dy), slice(x0 + dx, x1 + dx))


def _grouped(x: Tensor, w: Tensor, kernel_size: int) -> tuple[Tensor, Tensor]:
    """Views x as (N, G, C/G, H, W) and w as (N, G, K*K, H, W)."""
    n, c, h, wd = x.shape
    groups = w.shape[1] // (kernel_size * kernel_size)
    return (x.reshape(n, groups, c // groups, h, wd),
            w.reshape(n, groups, kernel_size * kernel_size, h, wd))


def _forward(x: Tensor, w: Tensor, kernel_size: int, dilation: int) -> Tensor:
    xg, wg = _grouped(x, w, kernel_size)
    center = (kernel_size * kernel_size) // 2
    # The centre tap always covers the whole image: start from it (no zero fill).
    out = xg * wg[:, :, center:center + 1]
    for tap, oy, ox, iy, ix in _windows(x.shape[2], x.shape[3], kernel_size, dilation):
        if tap == center:
            continue
        out[..., oy, ox].addcmul_(xg[..., iy, ix], wg[:, :, tap:tap + 1, oy, ox])
    return out.reshape(x.shape)


def _backward(grad: Tensor, x: Tensor, w: Tensor, kernel_size: int, dilation: int,
              need_x: bool, need_w: bool) -> tuple[Tensor | None, Tensor | None]:
    xg, wg = _grouped(x, w, kernel_size)
    gg = grad.reshape(xg.shape)
    grad_x = torch.zeros_like(xg) if need_x else None
    grad_w = torch.zeros_like(wg) if need_w else None
    for tap, oy, ox, iy, ix in _windows(x.shape[2], x.shape[3], kernel_size, dilation):
        g_win = gg[..., oy, ox]
        if grad_x is not None:
            # x[p + s] fed out[p] with weight w[tap, p]
            grad_x[..., iy, ix].addcmul_(g_win, wg[:, :, tap:tap + 1, oy, ox])
        if grad_w is not None:
            grad_w[:, :, tap, oy, ox] = (g_win * xg[..., iy, ix]).sum(dim=2)
    return (grad_x.reshape(x.shape) if grad_x is not None else None,
            grad_w.reshape(w.shape) if grad_w is not None else None)


@torch.library.custom_op("dfm::dynamic_channelwise_conv", mutates_args=())
def _dynamic_channelwise_conv_op(x: Tensor, w: Tensor, kernel_size: int = 3,
                                 dilation: int = 1) -> Tensor:
    check_dynamic_channelwise_args(tuple(x.shape), tuple(w.shape), kernel_size, dilation)
    return _forward(x.contiguous(), w.contiguous(), kernel_size, dilation)


@_dynamic_channelwise_conv_op.register_fake
def _(x: Tensor, w: Tensor, kernel_size: int = 3, dilation: int = 1) -> Tensor:
    if x.dim() != 4 or w.dim() != 4:
        raise ValueError("dynamic_channelwise_conv: x and w must be 4-D (N, C, H, W)")
    torch._check(w.shape[1] % (kernel_size * kernel_size) == 0)
    return x.new_empty(x.shape)


def _setup_context(ctx, inputs, output) -> None:
    x, w, kernel_size, dilation = inputs
    ctx.save_for_backward(x, w)
    ctx.kernel_size = kernel_size
    ctx.dilation = dilation


def _op_backward(ctx, grad: Tensor):
    x, w = ctx.saved_tensors
    need_x, need_w = ctx.needs_input_grad[0], ctx.needs_input_grad[1]
    grad_x, grad_w = _backward(grad.contiguous(), x.contiguous(), w.contiguous(),
                               ctx.kernel_size, ctx.dilation, need_x, need_w)
    return grad_x, grad_w, None, None


_dynamic_channelwise_conv_op.register_autograd(_op_backward, setup_context=_setup_context)


def dynamic_channelwise_conv(x: Tensor, w: Tensor, kernel_size: int = 3,
                             dilation: int = 1) -> Tensor:
    """Spatially variant channel-wise K x K convolution (see the module docstring).

    Args:
        x: (N, C, H, W) float tensor, the feature to filter (F_r in the DFM).
        w: (N, G*K*K, H, W) float tensor of per-pixel kernels, same dtype and
            device as x; C must be divisible by G.
        kernel_size: K, odd, >= 1.
        dilation: spacing of the taps, >= 1.

    Returns:
        (N, C, H, W) tensor, x's dtype.

    Raises:
        ValueError: bad ranks, channel counts, sizes, kernel_size or dilation.
        TypeError: x and w differ in dtype or device.
    """
    check_dynamic_channelwise_args(tuple(x.shape), tuple(w.shape), kernel_size, dilation)
    if x.dtype != w.dtype or x.device != w.device:
        raise TypeError(f"dynamic_channelwise_conv: x ({x.dtype}, {x.device}) and w "
                        f"({w.dtype}, {w.device}) must share dtype and device")
    return torch.ops.dfm.dynamic_channelwise_conv(x, w, kernel_size, dilation)
