"""An official-layout RTFNet state_dict built from BRIEF §2's key patterns.

Independent of the model code under test: key names and shapes are written
out from the published layout (torchvision ResNet trunks renamed
``encoder_rgb_*`` / ``encoder_thermal_*``; ``deconv{1..5}.{0,1}`` decoder
blocks with ``upsample.{0,1}`` in block 1).
"""

from __future__ import annotations

import torch

__all__ = ["official_rtfnet_state_dict"]

_BLOCKS = {18: ("basic", (2, 2, 2, 2)), 34: ("basic", (3, 4, 6, 3)),
           50: ("bottleneck", (3, 4, 6, 3)), 101: ("bottleneck", (3, 4, 23, 3)),
           152: ("bottleneck", (3, 8, 36, 3))}


def _bn(sd: dict, prefix: str, c: int) -> None:
    sd[f"{prefix}.weight"] = torch.ones(c)
    sd[f"{prefix}.bias"] = torch.zeros(c)
    sd[f"{prefix}.running_mean"] = torch.zeros(c)
    sd[f"{prefix}.running_var"] = torch.ones(c)
    sd[f"{prefix}.num_batches_tracked"] = torch.tensor(0)


def _conv(sd: dict, key: str, cout: int, cin: int, k: int, gen: torch.Generator) -> None:
    sd[key] = torch.randn(cout, cin, k, k, generator=gen) * 0.01


def _encoder(sd: dict, prefix: str, depth: int, in_ch: int, gen: torch.Generator) -> None:
    kind, layers = _BLOCKS[depth]
    expansion = 1 if kind == "basic" else 4
    _conv(sd, f"{prefix}_conv1.weight", 64, in_ch, 7, gen)
    _bn(sd, f"{prefix}_bn1", 64)
    inplanes = 64
    for li, (planes, blocks) in enumerate(zip((64, 128, 256, 512), layers), start=1):
        for b in range(blocks):
            p = f"{prefix}_layer{li}.{b}"
            stride = 2 if (b == 0 and li > 1) else 1
            if kind == "basic":
                _conv(sd, f"{p}.conv1.weight", planes, inplanes, 3, gen)
                _bn(sd, f"{p}.bn1", planes)
                _conv(sd, f"{p}.conv2.weight", planes, planes, 3, gen)
                _bn(sd, f"{p}.bn2", planes)
            else:
                _conv(sd, f"{p}.conv1.weight", planes, inplanes, 1, gen)
                _bn(sd, f"{p}.bn1", planes)
                _conv(sd, f"{p}.conv2.weight", planes, planes, 3, gen)
                _bn(sd, f"{p}.bn2", planes)
                _conv(sd, f"{p}.conv3.weight", planes * 4, planes, 1, gen)
                _bn(sd, f"{p}.bn3", planes * 4)
            if b == 0 and (stride != 1 or inplanes != planes * expansion):
                _conv(sd, f"{p}.downsample.0.weight", planes * expansion, inplanes, 1, gen)
                _bn(sd, f"{p}.downsample.1", planes * expansion)
            inplanes = planes * expansion


def _trans(sd: dict, p: str, inplanes: int, planes: int, upsample: bool,
           gen: torch.Generator) -> None:
    _conv(sd, f"{p}.conv1.weight", planes, inplanes, 1, gen)
    _bn(sd, f"{p}.bn1", planes)
    _conv(sd, f"{p}.conv2.weight", planes, planes, 3, gen)
    _bn(sd, f"{p}.bn2", planes)
    if upsample:  # ConvTranspose2d weight is (in, out, k, k)
        sd[f"{p}.conv3.weight"] = torch.randn(planes, planes, 2, 2, generator=gen) * 0.01
        sd[f"{p}.upsample.0.weight"] = torch.randn(inplanes, planes, 2, 2, generator=gen) * 0.01
        _bn(sd, f"{p}.upsample.1", planes)
    else:
        _conv(sd, f"{p}.conv3.weight", planes, planes, 3, gen)
    _bn(sd, f"{p}.bn3", planes)


def official_rtfnet_state_dict(depth: int, n_class: int, *, thermal_channels: int = 1,
                               seed: int = 0) -> dict[str, torch.Tensor]:
    """Random weights in the official RTFNet key layout for ``depth`` and ``n_class``."""
    gen = torch.Generator().manual_seed(seed)
    sd: dict[str, torch.Tensor] = {}
    _encoder(sd, "encoder_rgb", depth, 3, gen)
    _encoder(sd, "encoder_thermal", depth, thermal_channels, gen)
    widths = [2048, 1024, 512, 256, 128] if depth >= 50 else [512, 256, 128, 64, 32]
    widths.append(n_class)
    for k in range(5):
        _trans(sd, f"deconv{k + 1}.0", widths[k], widths[k], False, gen)
        _trans(sd, f"deconv{k + 1}.1", widths[k], widths[k + 1], True, gen)
    return sd
