"""ResNet-18/34/50/101/152 encoders with torchvision's module and parameter names.

Written in the project (torchvision does not install beside our torch), with
the same layout as ``torchvision.models.resnet`` (v1.5: stride on the 3x3 conv
of a Bottleneck), so torchvision-layout ImageNet weights load with
:func:`load_torchvision_state_dict`. The classifier (``avgpool``/``fc``) is
omitted: RTFNet uses the convolutional stages only.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor, nn

__all__ = [
    "BasicBlock",
    "Bottleneck",
    "ResNet",
    "load_torchvision_state_dict",
    "resnet",
]


def conv3x3(in_planes: int, out_planes: int, stride: int = 1) -> nn.Conv2d:
    """3x3 convolution with padding 1, no bias."""
    return nn.Conv2d(in_planes, out_planes, 3, stride=stride, padding=1, bias=False)


def conv1x1(in_planes: int, out_planes: int, stride: int = 1) -> nn.Conv2d:
    """1x1 convolution, no bias."""
    return nn.Conv2d(in_planes, out_planes, 1, stride=stride, bias=False)


class BasicBlock(nn.Module):
    """Two 3x3 convs with a residual (ResNet-18/34)."""

    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1,
                 downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = conv3x3(inplanes, planes, stride)
        self.bn1 = nn.BatchNorm2d(planes)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = conv3x3(planes, planes)
        self.bn2 = nn.BatchNorm2d(planes)
        self.downsample = downsample

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    """1x1 - 3x3 (strided) - 1x1 convs with a residual (ResNet-50/101/152)."""

    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1,
                 downsample: nn.Module | None = None) -> None:
        super().__init__()
        self.conv1 = conv1x1(inplanes, planes)
        self.bn1 = nn.BatchNorm2d(planes)
        self.conv2 = conv3x3(planes, planes, stride)
        self.bn2 = nn.BatchNorm2d(planes)
        self.conv3 = conv1x1(planes, planes * self.expansion)
        self.bn3 = nn.BatchNorm2d(planes * self.expansion)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = downsample

    def forward(self, x: Tensor) -> Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


class ResNet(nn.Module):
    """ResNet trunk: ``conv1, bn1, relu, maxpool, layer1..layer4`` (torchvision names).

    Args:
        block: :class:`BasicBlock` or :class:`Bottleneck`.
        layers: blocks per stage, e.g. ``(3, 4, 6, 3)`` for ResNet-50.
        in_channels: input channels of ``conv1``.
        width: base width (64 is ResNet): stem channels; stage k has
            ``width * 2**(k-1)`` planes.

    ``forward`` maps (N, in_channels, H, W) to the layer4 feature
    (N, 8 * width * expansion, H/32, W/32).
    """

    def __init__(self, block: type[BasicBlock | Bottleneck], layers: tuple[int, ...],
                 in_channels: int = 3, width: int = 64) -> None:
        super().__init__()
        self.inplanes = width
        self.conv1 = nn.Conv2d(in_channels, width, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        self.layer1 = self._make_layer(block, width, layers[0])
        self.layer2 = self._make_layer(block, 2 * width, layers[1], stride=2)
        self.layer3 = self._make_layer(block, 4 * width, layers[2], stride=2)
        self.layer4 = self._make_layer(block, 8 * width, layers[3], stride=2)
        self.out_channels = 8 * width * block.expansion
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def _make_layer(self, block: type[BasicBlock | Bottleneck], planes: int, blocks: int,
                    stride: int = 1) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.inplanes != planes * block.expansion:
            downsample = nn.Sequential(conv1x1(self.inplanes, planes * block.expansion, stride),
                                       nn.BatchNorm2d(planes * block.expansion))
        layers = [block(self.inplanes, planes, stride, downsample)]
        self.inplanes = planes * block.expansion
        layers += [block(self.inplanes, planes) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        return self.layer4(self.layer3(self.layer2(self.layer1(x))))


_SPECS: dict[int, tuple[type[BasicBlock | Bottleneck], tuple[int, ...]]] = {
    18: (BasicBlock, (2, 2, 2, 2)),
    34: (BasicBlock, (3, 4, 6, 3)),
    50: (Bottleneck, (3, 4, 6, 3)),
    101: (Bottleneck, (3, 4, 23, 3)),
    152: (Bottleneck, (3, 8, 36, 3)),
}


def resnet(depth: int, *, in_channels: int = 3, width: int = 64) -> ResNet:
    """Build a ResNet trunk of the given depth (18, 34, 50, 101 or 152) and base width.

    Raises:
        ValueError: unsupported depth.
    """
    if depth not in _SPECS:
        raise ValueError(f"ResNet depth must be one of {sorted(_SPECS)}, got {depth}")
    block, layers = _SPECS[depth]
    return ResNet(block, layers, in_channels=in_channels, width=width)


def load_torchvision_state_dict(model: ResNet, state_dict: Mapping[str, Tensor]) -> list[str]:
    """Load torchvision-layout ImageNet weights into ``model``, strictly.

    The classifier keys (``fc.*``) are dropped. A 1-channel ``conv1`` takes
    the channel mean of a 3-channel checkpoint's ``conv1`` (RTFNet's
    initialisation of the second encoder).

    Returns:
        The checkpoint keys that were dropped.

    Raises:
        KeyError / RuntimeError: missing or unexpected keys, shape mismatches
        (from ``load_state_dict(strict=True)``).
    """
    sd = {k.removeprefix("module."): v for k, v in state_dict.items()}
    dropped = [k for k in sd if k.startswith("fc.")]
    for k in dropped:
        del sd[k]
    w = sd.get("conv1.weight")
    if w is not None and model.conv1.in_channels == 1 and w.shape[1] == 3:
        sd["conv1.weight"] = w.mean(dim=1, keepdim=True)
    with torch.no_grad():
        model.load_state_dict(sd, strict=True)
    return dropped
