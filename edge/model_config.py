"""The model config: :class:`ModelConfig` and the named setups (``edge/configs/setups``).

Resolution order for a model: dataclass defaults < setup YAML < user YAML
file (which names its base setup with ``setup:``) < ``--set`` overrides, each
step through :func:`edge.overrides.apply_overrides` (type-checked, errors
name the key).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from edge.errors import ConfigError
from edge.overrides import apply_overrides, load_yaml

__all__ = [
    "SETUP_NAMES",
    "ModelConfig",
    "backbone_name",
    "fusion_channels",
    "load_model_config",
    "resolved_second_norm",
    "setup_overrides",
]

SETUP_DIR = Path(__file__).with_name("configs") / "setups"
#: The paper's ablation setups (Tab. I) and the FuseNet pair, in display order.
SETUP_NAMES: tuple[str, ...] = ("A", "B", "C", "D", "E", "F", "G", "fusenet", "dfm-fusenet")

_RESNET_DEPTHS = (18, 34, 50, 101, 152)
_FUSIONS = ("add", "concat", "dfm", "depth_aware")


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """Everything that defines a network (and is stored in its checkpoint).

    Attributes:
        setup: name of the setup this config derives from (``A``..``G``,
            ``fusenet``, ``dfm-fusenet``) or a user label.
        description: one line for tables.
        family: ``rtfnet`` (two ResNet encoders, Sun et al. 2019) or
            ``fusenet`` (two VGG16-BN encoders, Hazirbas et al. 2016).
        depth: ResNet depth for ``rtfnet`` (18/34/50/101/152); 16 for ``fusenet``.
        width: ResNet base width for ``rtfnet``: channels of the stem and
            of layer1's 3x3 convs; the stages use ``width * (1, 2, 4, 8)``
            (times 4 at the Bottleneck outputs). 64 is ResNet (and the paper);
            a smaller width (a multiple of 8) is a thinner network with the
            same layout, which only the CPU smoke setup uses. ``fusenet``: 64.
        fusion: fusion at ``fusion_points``: ``add``, ``concat`` (1x1 conv
            2C -> C), ``dfm`` (dynamic fusion module), ``depth_aware``
            (setup F). Points not listed use ``add``.
        fusion_points: 1-based fusion points (1 = stem, 5 = last encoder stage).
        num_classes: output classes; GMRP uses 3.
        class_names: one name per class.
        second_modality: ``tdisp``, ``disparity``, ``normal``, ``elevation`` or ``hha``.
        second_channels: channels of the second input (1 or 3; must match the modality).
        input_height, input_width: network input size in pixels, multiples of 32.
        dfm_kernel_size: K of the DFM's dynamic channel-wise kernels (paper: 3).
        dfm_dilation: dilation of those kernels.
        dfm_groups: kernel groups G per fusion point (C/G channels share a
            kernel); 0 means G = C, one kernel per channel (the paper's case).
        dfm_reduction: r of the W1 generator's bottleneck (C -> C/r -> G*K*K).
        dfm_mixture: M, number of learned C x C kernels mixed per sample into W2.
        da_alpha: alpha of the depth-aware similarity exp(-alpha |D(p) - D(q)|).
        da_pool: setup F: depth-aware average pooling replaces the RGB stem's max pooling.
        rgb_mean, rgb_std: RGB normalisation (on [0, 1] values), ImageNet's.
        second_mean, second_std: second-modality normalisation per channel;
            empty means the modality's default (``kernels.MODALITY_DEFAULT_NORM``).
        anomaly_prob: the trained model's operating point: a pixel is a road
            anomaly where the softmax probability of the anomaly class is
            ``>=`` this, elsewhere the most probable of the other classes
            (:func:`edge.postprocess.class_map`); None = plain argmax. Set by
            ``edge-train --set operating_point=true`` from the validation labels,
            or by hand (``--set anomaly_prob=0.8``); carried into the metadata.
        outline_prob: the operating point with the colour outline
            (:func:`edge.postprocess.colour_outline`): where a model has one,
            edge-run and edge-eval cut its anomalies by colour at this
            threshold (``--set outline=none`` for the plain decision at
            ``anomaly_prob``). Set by ``edge-train --set operating_point=true
            --set outline_point=true``, or by hand; carried into the metadata.
    """

    setup: str = "A"
    description: str = ""
    family: str = "rtfnet"
    depth: int = 50
    width: int = 64
    fusion: str = "add"
    fusion_points: tuple[int, ...] = (1, 2, 3, 4, 5)
    num_classes: int = 3
    class_names: tuple[str, ...] = ("background", "drivable", "anomaly")
    second_modality: str = "tdisp"
    second_channels: int = 1
    input_height: int = 320
    input_width: int = 480
    dfm_kernel_size: int = 3
    dfm_dilation: int = 1
    dfm_groups: int = 0
    dfm_reduction: int = 16
    dfm_mixture: int = 4
    da_alpha: float = 8.3
    da_pool: bool = True
    rgb_mean: tuple[float, ...] = (0.485, 0.456, 0.406)
    rgb_std: tuple[float, ...] = (0.229, 0.224, 0.225)
    second_mean: tuple[float, ...] = ()
    second_std: tuple[float, ...] = ()
    anomaly_prob: float | None = None
    outline_prob: float | None = None

    def __post_init__(self) -> None:
        _validate_model(self)


def backbone_name(cfg: ModelConfig) -> str:
    """Human label of the network: ``RTFNet50``, ``RTFNet18``, ``FuseNet``."""
    if cfg.family == "fusenet":
        return "FuseNet"
    return f"RTFNet{cfg.depth}" + ("" if cfg.width == 64 else f"-w{cfg.width}")


def fusion_channels(family: str, depth: int, width: int = 64) -> tuple[int, ...]:
    """Channels of the five fusion points of a family/depth/base width (BRIEF §2).

    RTFNet at width 64: ``(64, 256, 512, 1024, 2048)`` for ResNet-50/101/152,
    ``(64, 64, 128, 256, 512)`` for ResNet-18/34; another width scales them.
    """
    if family == "fusenet":
        return (64, 128, 256, 512, 512)
    e = 4 if depth >= 50 else 1
    return (width, width * e, 2 * width * e, 4 * width * e, 8 * width * e)


def _modality_tables() -> tuple[Mapping[str, int], Mapping[str, tuple[Any, Any]]]:
    from edge._kernels import kernels

    return kernels.MODALITY_CHANNELS, kernels.MODALITY_DEFAULT_NORM


def _validate_model(cfg: ModelConfig) -> None:
    if cfg.family not in ("rtfnet", "fusenet"):
        raise ConfigError(f"family: unknown family {cfg.family!r}; use 'rtfnet' or 'fusenet'")
    if cfg.family == "rtfnet" and cfg.depth not in _RESNET_DEPTHS:
        raise ConfigError(f"depth: {cfg.depth} is not a ResNet depth; use one of "
                          f"{', '.join(map(str, _RESNET_DEPTHS))}")
    if cfg.family == "fusenet" and cfg.depth != 16:
        raise ConfigError(f"depth: FuseNet uses VGG16 encoders, so depth must be 16, "
                          f"got {cfg.depth}")
    if cfg.family == "fusenet" and cfg.width != 64:
        raise ConfigError(f"width: FuseNet's VGG16 encoders have a fixed width (64), "
                          f"got {cfg.width}")
    if cfg.width < 8 or cfg.width % 8:
        raise ConfigError(f"width: {cfg.width} is not a positive multiple of 8; use 64 "
                          f"(ResNet) or a smaller multiple of 8 for a thinner network")
    if cfg.fusion not in _FUSIONS:
        raise ConfigError(f"fusion: unknown fusion {cfg.fusion!r}; use one of "
                          f"{', '.join(_FUSIONS)}")
    if not cfg.fusion_points or any(p not in (1, 2, 3, 4, 5) for p in cfg.fusion_points):
        raise ConfigError(f"fusion_points: {list(cfg.fusion_points)} must be a non-empty "
                          f"subset of [1, 2, 3, 4, 5]")
    if len(set(cfg.fusion_points)) != len(cfg.fusion_points):
        raise ConfigError(f"fusion_points: {list(cfg.fusion_points)} has duplicates")
    if cfg.fusion == "depth_aware" and cfg.family != "rtfnet":
        raise ConfigError("fusion: 'depth_aware' is defined for the rtfnet family only")
    for key in ("input_height", "input_width"):
        value = getattr(cfg, key)
        if value < 32 or value % 32:
            lo, hi = max(32, value // 32 * 32), (value // 32 + 1) * 32
            raise ConfigError(f"{key}: {value} is not a positive multiple of 32 "
                              f"(RTFNet downsamples by 32); use {lo} or {hi}")
    if cfg.num_classes < 2:
        raise ConfigError(f"num_classes: need at least 2 classes, got {cfg.num_classes}")
    if len(cfg.class_names) != cfg.num_classes:
        raise ConfigError(f"class_names: {len(cfg.class_names)} names for num_classes="
                          f"{cfg.num_classes}; give one name per class")
    channels, _ = _modality_tables()
    if cfg.second_modality not in channels:
        raise ConfigError(f"second_modality: unknown modality {cfg.second_modality!r}; "
                          f"use one of {', '.join(channels)}")
    if cfg.second_channels != channels[cfg.second_modality]:
        raise ConfigError(f"second_channels: {cfg.second_modality!r} has "
                          f"{channels[cfg.second_modality]} channel(s), got "
                          f"{cfg.second_channels}")
    for key, n in (("rgb_mean", 3), ("rgb_std", 3), ("second_mean", cfg.second_channels),
                   ("second_std", cfg.second_channels)):
        value = getattr(cfg, key)
        if key.startswith("second") and not value:
            continue
        if len(value) != n:
            raise ConfigError(f"{key}: expected {n} value(s), got {list(value)}")
        if key.endswith("std") and any(v <= 0 for v in value):
            raise ConfigError(f"{key}: standard deviations must be > 0, got {list(value)}")
    k = cfg.dfm_kernel_size
    if k < 1 or k % 2 == 0:
        raise ConfigError(f"dfm_kernel_size: must be odd and >= 1, got {k}")
    for key in ("dfm_dilation", "dfm_reduction", "dfm_mixture"):
        if getattr(cfg, key) < 1:
            raise ConfigError(f"{key}: must be >= 1, got {getattr(cfg, key)}")
    if cfg.dfm_groups < 0:
        raise ConfigError(f"dfm_groups: must be 0 (one kernel per channel) or a positive "
                          f"group count, got {cfg.dfm_groups}")
    if cfg.fusion == "dfm" and cfg.dfm_groups:
        chans = fusion_channels(cfg.family, cfg.depth, cfg.width)
        bad = [chans[p - 1] for p in cfg.fusion_points if chans[p - 1] % cfg.dfm_groups]
        if bad:
            raise ConfigError(f"dfm_groups: {cfg.dfm_groups} does not divide the channel "
                              f"count(s) {bad} of the DFM fusion points; use a divisor of "
                              f"{min(chans[p - 1] for p in cfg.fusion_points)} or 0")
    if cfg.da_alpha <= 0:
        raise ConfigError(f"da_alpha: must be > 0, got {cfg.da_alpha}")
    for key in ("anomaly_prob", "outline_prob"):
        value = getattr(cfg, key)
        if value is None:
            continue
        if not 0 < value < 1:
            raise ConfigError(f"{key}: the anomaly probability threshold must be in "
                              f"(0, 1), e.g. 0.8, or null for argmax; got {value}")
        from edge.metrics.segmentation import benchmark_class_indices

        if "anomaly" not in benchmark_class_indices(cfg.class_names):
            raise ConfigError(f"{key}: the model has no anomaly class "
                              f"({', '.join(cfg.class_names)}); leave it null")


def resolved_second_norm(cfg: ModelConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The second modality's (mean, std) per channel: the config's or the modality default."""
    if cfg.second_mean and cfg.second_std:
        return tuple(cfg.second_mean), tuple(cfg.second_std)
    _, norms = _modality_tables()
    mean, std = norms[cfg.second_modality]
    mean = tuple(float(v) for v in (mean if isinstance(mean, Iterable) else [mean]))
    std = tuple(float(v) for v in (std if isinstance(std, Iterable) else [std]))
    return (tuple(cfg.second_mean) or mean, tuple(cfg.second_std) or std)


def _setup_file(name: str) -> Path:
    for known in SETUP_NAMES:
        if name.lower() == known.lower():
            return SETUP_DIR / f"{known}.yaml"
    close = difflib.get_close_matches(name, SETUP_NAMES, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise ConfigError(f"unknown setup {name!r}; {hint}known setups: {', '.join(SETUP_NAMES)} "
                      f"(or a path to a YAML config)")


def load_model_config(setup_or_config: str | Path | Mapping[str, Any] | ModelConfig,
                      overrides: Mapping[str, Any] | None = None) -> ModelConfig:
    """Resolve a model config from a setup name, a YAML path, a dict or a config.

    Args:
        setup_or_config: ``"E"`` (a named setup, case-insensitive for A-G),
            a path to a YAML file whose keys override the setup named by its
            ``setup`` key (default ``A``), a mapping of the same keys (e.g. the
            ``config`` of a checkpoint), or a :class:`ModelConfig`.
        overrides: ``--set`` style overrides applied last.

    Raises:
        ConfigError: unknown setup, unreadable file, unknown key, bad value.
    """
    if isinstance(setup_or_config, ModelConfig):
        return apply_overrides(setup_or_config, overrides, source="overrides")
    if isinstance(setup_or_config, Mapping):
        data, source = dict(setup_or_config), "config dict"
    else:
        path = Path(str(setup_or_config))
        if path.suffix.lower() in (".yaml", ".yml") or path.is_file():
            data, source = load_yaml(path), str(path)
        else:
            _setup_file(str(setup_or_config))  # raises for an unknown setup name
            data, source = {"setup": str(setup_or_config)}, ""
    base_name = str(data.get("setup", "A"))
    base_file = _setup_file(base_name) if _is_setup_name(base_name) else None
    cfg = ModelConfig()
    if base_file is not None:
        cfg = apply_overrides(cfg, load_yaml(base_file), source=base_file.name)
    if source:
        cfg = apply_overrides(cfg, data, source=source)
    return apply_overrides(cfg, overrides, source="--set")


def setup_overrides(setup: str | Path | Mapping[str, Any] | ModelConfig,
                    overrides: Mapping[str, Any] | None = None, **fixed: Any) -> dict[str, Any]:
    """The overrides of one setup among several (a profile, a benchmark): ``overrides``
    and ``fixed`` (``input_height=...``), less ``depth`` for a FuseNet setup (VGG16 has
    one depth), so one ``--set depth=50`` applies to every RTFNet setup of the run.

    Raises:
        ConfigError: ``setup`` is unknown or unreadable.
    """
    extra = {**(overrides or {}), **fixed}
    if load_model_config(setup).family == "fusenet":
        extra.pop("depth", None)
    return extra


def _is_setup_name(name: str) -> bool:
    return any(name.lower() == known.lower() for known in SETUP_NAMES)
