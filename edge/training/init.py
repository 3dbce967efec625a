"""Initialising a network before training: ImageNet backbones or an official RTFNet checkpoint.

- :func:`load_backbone_weights`: a torchvision-layout ResNet state_dict
  (e.g. ``resnet50-0676ba61.pth``) into **both** encoders; the classifier is
  dropped and a 1-channel second encoder's conv1 takes the channel mean of
  the RGB conv1 (RTFNet's initialisation), via
  :func:`edge.models.resnet.load_torchvision_state_dict`.
- :func:`load_init_checkpoint`: an official RTFNet checkpoint (bare
  state_dict in the official key layout, optionally ``module.``-prefixed or
  under ``"model"`` / ``"state_dict"``; our own checkpoints qualify too),
  loaded with ``load_official_state_dict(strict=False)``: a DFM setup gets
  the shared encoder / decoder weights and reports its new fusion modules
  as missing; tensors of another shape (e.g. a 9-class MFNet decoder head
  for our 3 classes) are skipped and reported.
- :func:`shift_output_bias`: an optional start-up shift of RTFNet's output
  layer (see the function).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import nn

from edge.errors import ConfigError, InputError
from edge.models import LoadReport, load_official_state_dict
from edge.models.resnet import load_torchvision_state_dict, resnet

__all__ = ["load_backbone_weights", "load_init_checkpoint", "read_state_dict",
           "shift_output_bias"]

_ENCODER_PARTS = ("conv1", "bn1", "layer1", "layer2", "layer3", "layer4")


def read_state_dict(path: str | os.PathLike[str], what: str) -> Mapping[str, torch.Tensor]:
    """A state_dict from a torch file: bare, or under ``model`` / ``state_dict``.

    Raises:
        InputError: missing or unreadable file, or no tensors in it.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{what} {p} does not exist")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot read {what} {p}: {first}") from None
    for key in ("model", "state_dict"):
        if isinstance(obj, Mapping) and isinstance(obj.get(key), Mapping):
            obj = obj[key]
    if not isinstance(obj, Mapping) or not any(isinstance(v, torch.Tensor)
                                               for v in obj.values()):
        raise InputError(f"{what} {p} holds no state_dict of tensors")
    return {str(k): v for k, v in obj.items() if isinstance(v, torch.Tensor)}


def load_backbone_weights(model: nn.Module, path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load torchvision-layout ImageNet ResNet weights into both encoders of an RTFNet.

    Returns:
        ``{"path", "depth", "dropped": [checkpoint keys not used]}``.

    Raises:
        ConfigError: the model is not an RTFNet (FuseNet uses VGG16 encoders) or not
            of ResNet width 64.
        InputError: unreadable file or a ResNet of another depth.
    """
    cfg = model.config
    if cfg.family != "rtfnet":
        raise ConfigError(f"--backbone-weights loads ResNet weights; setup {cfg.setup!r} "
                          f"has {cfg.family} encoders")
    if cfg.width != 64:
        raise ConfigError(f"--backbone-weights loads ImageNet ResNet weights (width 64); "
                          f"this model has width {cfg.width}; drop the width key or the "
                          f"weights")
    sd = read_state_dict(path, "backbone weights")
    dropped: list[str] = []
    for stream, channels in (("rgb", 3), ("thermal", cfg.second_channels)):
        trunk = resnet(cfg.depth, in_channels=channels)
        try:
            dropped = load_torchvision_state_dict(trunk, sd)
        except (KeyError, RuntimeError) as exc:
            first = str(exc).strip().splitlines()[0][:160]
            raise InputError(f"backbone weights {path} do not fit a ResNet-{cfg.depth} "
                             f"({first}); pass the torchvision resnet{cfg.depth} weights"
                             ) from None
        for part in _ENCODER_PARTS:
            getattr(model, f"encoder_{stream}_{part}").load_state_dict(
                getattr(trunk, part).state_dict())
    return {"path": str(path), "depth": cfg.depth, "dropped": dropped}


def load_init_checkpoint(model: nn.Module, path: str | os.PathLike[str]) -> LoadReport:
    """Load an official RTFNet checkpoint non-strictly and report what did not load.

    Raises:
        InputError: unreadable file; the second encoder's conv1 takes another
            number of channels than the model's modality; or no key matches.
    """
    sd = read_state_dict(path, "init checkpoint")
    report = load_official_state_dict(model, sd, strict=False)
    for key, want, got in report.mismatched:
        if key == "encoder_thermal_conv1.weight":
            cfg = model.config
            raise InputError(f"init checkpoint {path}: its second encoder takes {got[1]} "
                             f"channel(s), the model's {cfg.second_modality!r} input takes "
                             f"{want[1]}; use --set second_modality=... to match it")
    if not report.loaded:
        raise InputError(f"no tensor of {path} matches the model ({report.describe()}); "
                         f"is it an RTFNet-{model.config.depth} checkpoint?")
    return report


def shift_output_bias(model: nn.Module, shift: float) -> None:
    """Add ``shift`` to the BatchNorm bias that ends RTFNet's residual output path.

    RTFNet's logits are ``relu(bn3(...) + upsample(x))`` (the official network
    ends in a ReLU). From random weights about half of each class's output
    pre-activations are negative, and a class whose pre-activation becomes
    negative everywhere (a rare class pushed down at every other pixel)
    receives no gradient again. A positive shift of the ``deconv5.1.upsample``
    BatchNorm bias (``beta``) starts every class in the ReLU's linear range.
    Only for training from scratch (a trained head keeps its own); FuseNet
    has no final ReLU and is left unchanged.
    """
    if shift == 0 or model.config.family != "rtfnet":
        return
    with torch.no_grad():
        model.deconv5[1].upsample[1].bias.add_(float(shift))
