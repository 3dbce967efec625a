"""The depth-aware guiding map D of setup F.

BRIEF §4: D is the second modality, resized to each feature size and scaled
to [0, 1]. The project's reading: D = the channel mean of the network's
second input, min-max scaled per sample over the image (so it does not
depend on the input normalisation, an affine map), then average-pooled by 2
per level of the encoder (exact, since H and W are multiples of 32).
"""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

__all__ = ["guide_map", "guide_pyramid"]


def guide_map(second: Tensor, eps: float = 1e-6) -> Tensor:
    """(N, c, H, W) second input -> (N, 1, H, W) guide in [0, 1]."""
    d = second.mean(dim=1, keepdim=True)
    lo = d.amin(dim=(2, 3), keepdim=True)
    hi = d.amax(dim=(2, 3), keepdim=True)
    return (d - lo) / (hi - lo + eps)


def guide_pyramid(second: Tensor, levels: int) -> list[Tensor]:
    """Guides at strides 1, 2, ..., 2**levels: element k is (N, 1, H/2**k, W/2**k)."""
    out = [guide_map(second)]
    for _ in range(levels):
        out.append(F.avg_pool2d(out[-1], 2))
    return out
