"""ResNet trunks: torchvision layout and weight loading."""

from __future__ import annotations

import pytest
import torch

from edge.models.resnet import load_torchvision_state_dict, resnet
from tests.helpers.official_rtfnet import official_rtfnet_state_dict

# torchvision ResNet parameter counts without the 1000-class fc layer
TORCHVISION_TRUNK_PARAMS = {18: 11_689_512 - 513_000, 50: 25_557_032 - 2_049_000}


@pytest.mark.parametrize("depth", [18, 50])
def test_parameter_counts_equal_torchvision(depth):
    net = resnet(depth)
    assert sum(p.numel() for p in net.parameters()) == TORCHVISION_TRUNK_PARAMS[depth]


def test_torchvision_layout_weights_load_and_one_channel_conv1_takes_the_mean():
    official = official_rtfnet_state_dict(18, 3)
    tv = {k.removeprefix("encoder_rgb_"): v for k, v in official.items()
          if k.startswith("encoder_rgb_")}
    tv["fc.weight"] = torch.zeros(1000, 512)
    tv["fc.bias"] = torch.zeros(1000)
    rgb = resnet(18)
    assert load_torchvision_state_dict(rgb, tv) == ["fc.weight", "fc.bias"]
    assert torch.equal(rgb.conv1.weight, tv["conv1.weight"])
    mono = resnet(18, in_channels=1)
    load_torchvision_state_dict(mono, tv)
    torch.testing.assert_close(mono.conv1.weight, tv["conv1.weight"].mean(1, keepdim=True))


def test_output_stride_and_channels():
    net = resnet(50).eval()
    with torch.no_grad():
        y = net(torch.zeros(1, 3, 64, 96))
    assert y.shape == (1, 2048, 2, 3)


@pytest.mark.parametrize("depth,width,channels", [(18, 16, [16, 16, 32, 64, 128]),
                                                   (50, 8, [8, 32, 64, 128, 256])])
def test_a_thinner_width_scales_every_stage(depth, width, channels):
    """Stem, layer1..layer4 outputs: width x (1, e, 2e, 4e, 8e), the same strides."""
    net = resnet(depth, width=width).eval()
    x = torch.zeros(1, 3, 64, 96)
    outs = [net.relu(net.bn1(net.conv1(x)))]
    y = net.maxpool(outs[0])
    for layer in (net.layer1, net.layer2, net.layer3, net.layer4):
        y = layer(y)
        outs.append(y)
    assert [o.shape[1] for o in outs] == channels and net.out_channels == channels[-1]
    assert [o.shape[2:] for o in outs] == [(32, 48), (16, 24), (8, 12), (4, 6), (2, 3)]


def test_unknown_depth_is_named():
    with pytest.raises(ValueError, match="depth must be one of"):
        resnet(20)
