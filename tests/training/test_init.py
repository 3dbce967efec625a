"""Initialisation from torchvision ImageNet weights and from official RTFNet checkpoints."""

from __future__ import annotations

import pytest
import torch

from edge.errors import ConfigError, InputError
from edge.models import build_model
from edge.models.resnet import resnet
from edge.training.init import load_backbone_weights, load_init_checkpoint, shift_output_bias
from tests.helpers.tiny import TINY


@pytest.fixture(scope="module")
def imagenet18(tmp_path_factory):
    """A torchvision-layout ResNet-18 state_dict with random weights and an fc head."""
    torch.manual_seed(5)
    trunk = resnet(18)
    for p in trunk.parameters():
        torch.nn.init.normal_(p, std=0.05)
    sd = dict(trunk.state_dict())
    sd["fc.weight"], sd["fc.bias"] = torch.randn(1000, 512), torch.randn(1000)
    path = tmp_path_factory.mktemp("w") / "resnet18.pth"
    torch.save(sd, path)
    return path, sd


def test_backbone_weights_fill_both_encoders(imagenet18):
    path, sd = imagenet18
    model = build_model("E", **TINY)
    info = load_backbone_weights(model, path)
    assert sorted(info["dropped"]) == ["fc.bias", "fc.weight"]
    torch.testing.assert_close(model.encoder_rgb_conv1.weight, sd["conv1.weight"])
    torch.testing.assert_close(model.encoder_rgb_layer3[1].conv2.weight,
                               sd["layer3.1.conv2.weight"])
    torch.testing.assert_close(model.encoder_thermal_layer4[0].bn1.running_var,
                               sd["layer4.0.bn1.running_var"])
    torch.testing.assert_close(model.encoder_thermal_conv1.weight,
                               sd["conv1.weight"].mean(dim=1, keepdim=True))


def test_backbone_of_another_depth_is_refused(imagenet18, tmp_path):
    model = build_model("E", depth=34, dfm_groups=8)
    with pytest.raises(InputError, match="ResNet-34"):
        load_backbone_weights(model, imagenet18[0])
    with pytest.raises(ConfigError, match="fusenet"):
        load_backbone_weights(build_model("fusenet"), imagenet18[0])
    with pytest.raises(ConfigError, match="width 16"):
        load_backbone_weights(build_model("E", **TINY, width=16), imagenet18[0])


def test_official_checkpoint_into_a_dfm_setup(tmp_path):
    torch.manual_seed(1)
    official = build_model("A", depth=18)                 # RTFNet-18: addition fusion
    path = tmp_path / "RTFNet_18.pth"
    torch.save({f"module.{k}": v for k, v in official.state_dict().items()}, path)
    model = build_model("E", **TINY)
    report = load_init_checkpoint(model, path)
    assert report.missing and all(k.startswith("fusion") for k in report.missing)
    assert not report.unexpected and not report.mismatched
    torch.testing.assert_close(model.deconv3[1].conv3.weight, official.deconv3[1].conv3.weight)
    torch.testing.assert_close(model.encoder_thermal_layer2[0].conv1.weight,
                               official.encoder_thermal_layer2[0].conv1.weight)


def test_official_checkpoint_of_another_modality_is_refused(tmp_path):
    other = build_model("A", depth=18, second_modality="normal", second_channels=3)
    path = tmp_path / "normal.pth"
    torch.save(other.state_dict(), path)
    with pytest.raises(InputError, match=r"takes 3 channel\(s\).*'tdisp' input takes 1"):
        load_init_checkpoint(build_model("E", **TINY), path)
    (tmp_path / "junk.pth").write_bytes(b"not a torch file")
    with pytest.raises(InputError, match="cannot read init checkpoint"):
        load_init_checkpoint(build_model("E", **TINY), tmp_path / "junk.pth")


def test_output_bias_shift_moves_the_logits_up():
    torch.manual_seed(2)
    model = build_model("E", **TINY).eval()
    rgb, second = torch.randn(1, 3, 64, 96), torch.randn(1, 1, 64, 96)
    with torch.no_grad():
        before = model(rgb, second)
        bias = model.deconv5[1].upsample[1].bias.clone()
        shift_output_bias(model, 2.5)
        after = model(rgb, second)
    torch.testing.assert_close(model.deconv5[1].upsample[1].bias, bias + 2.5)
    # the shift adds 2.5 before the final ReLU: where both are positive they differ by it
    both = (before > 0) & (after > 0)
    torch.testing.assert_close(after[both] - before[both], torch.full_like(after[both], 2.5))
    assert (after == 0).float().mean() < (before == 0).float().mean()
