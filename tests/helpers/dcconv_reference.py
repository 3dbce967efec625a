"""Plain-numpy reference of the dynamic channel-wise convolution (BRIEF op contract).

Written as explicit loops over channels and taps, independent of every
production implementation (torch shifted slices, ONNX decompositions, the
native ONNX Runtime kernel).
"""

from __future__ import annotations

import numpy as np

__all__ = ["dynamic_channelwise_conv_ref"]


def dynamic_channelwise_conv_ref(
    x: np.ndarray, w: np.ndarray, kernel_size: int = 3, dilation: int = 1
) -> np.ndarray:
    """out[n,c,h,w] = sum_{i,j} x[n,c,h+(i-r)d,w+(j-r)d] * w[n, g*K*K + i*K + j, h, w].

    Args:
        x: (N, C, H, W) float array.
        w: (N, G*K*K, H, W) float array, C divisible by G; channel c uses
            group g = c // (C // G).
        kernel_size: K, odd.
        dilation: d >= 1. Zero padding r*d with r = (K-1)//2.

    Returns:
        (N, C, H, W) array in x's dtype.
    """
    n, c, h, wd = x.shape
    k = kernel_size
    g = w.shape[1] // (k * k)
    per = c // g
    r = (k - 1) // 2
    pad = r * dilation
    xp = np.pad(x, ((0, 0), (0, 0), (pad, pad), (pad, pad)))
    out = np.zeros_like(x)
    for ch in range(c):
        gi = ch // per
        for i in range(k):
            for j in range(k):
                tap = xp[:, ch, i * dilation:i * dilation + h, j * dilation:j * dilation + wd]
                out[:, ch] += tap * w[:, gi * k * k + i * k + j]
    return out


def dynamic_channelwise_conv_unfold(x, w, kernel_size: int = 3, dilation: int = 1):
    """torch ``F.unfold`` reference of the same op (tests and benchmarks only).

    Materialises the (N, C, K*K, H*W) im2col buffer, multiplies it with the
    kernels broadcast per group and sums over the taps.
    """
    import torch.nn.functional as F

    n, c, h, wd = x.shape
    taps = kernel_size * kernel_size
    g = w.shape[1] // taps
    pad = (kernel_size - 1) // 2 * dilation
    cols = F.unfold(x, kernel_size, dilation=dilation, padding=pad)  # (N, C*K*K, H*W)
    cols = cols.view(n, g, c // g, taps, h * wd)
    kern = w.reshape(n, g, 1, taps, h * wd)
    return (cols * kern).sum(dim=3).view(n, c, h, wd)
