"""Typed configs loaded from YAML, with one source of defaults and CLI overrides.

A config is a frozen dataclass. Its field defaults are the only defaults;
named setups (``edge/configs/setups/<name>.yaml``) and user YAML files hold
overrides on top of them, and ``--set key=value`` (repeatable, the same keys)
overrides those. Every value is type-checked and every error names the key.

Resolution order for a model: dataclass defaults < setup YAML < user YAML
file (which names its base setup with ``setup:``) < ``--set`` overrides.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from edge.errors import ConfigError

__all__ = [
    "SETUP_NAMES",
    "ModelConfig",
    "apply_overrides",
    "backbone_name",
    "config_to_dict",
    "fusion_channels",
    "load_model_config",
    "load_yaml",
    "parse_set_args",
    "resolved_second_norm",
]

SETUP_DIR = Path(__file__).with_name("configs") / "setups"
#: The paper's ablation setups (Tab. I) and the FuseNet pair, in display order.
SETUP_NAMES: tuple[str, ...] = ("A", "B", "C", "D", "E", "F", "G", "fusenet", "dfm-fusenet")

_RESNET_DEPTHS = (18, 34, 50, 101, 152)
_FUSIONS = ("add", "concat", "dfm", "depth_aware")

T = TypeVar("T")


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


def resolved_second_norm(cfg: ModelConfig) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The second modality's (mean, std) per channel: the config's or the modality default."""
    if cfg.second_mean and cfg.second_std:
        return tuple(cfg.second_mean), tuple(cfg.second_std)
    _, norms = _modality_tables()
    mean, std = norms[cfg.second_modality]
    mean = tuple(float(v) for v in (mean if isinstance(mean, Iterable) else [mean]))
    std = tuple(float(v) for v in (std if isinstance(std, Iterable) else [std]))
    return (tuple(cfg.second_mean) or mean, tuple(cfg.second_std) or std)


# --------------------------------------------------------------------------- loading


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; one-line ConfigError for unreadable or non-mapping files."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read config file {p}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ConfigError(f"config file {p} is not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"config file {p} must hold a mapping of keys to values, "
                          f"got {type(data).__name__}")
    return data


def parse_set_args(items: Iterable[str] | None) -> dict[str, Any]:
    """Parse repeated ``--set key=value`` strings; values are YAML scalars/lists.

    ``--set depth=18 --set fusion_points=[1,5]`` -> ``{"depth": 18, "fusion_points": [1, 5]}``.
    """
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. --set depth=18")
        try:
            out[key] = yaml.safe_load(raw) if raw.strip() else ""
        except yaml.YAMLError:
            out[key] = raw
    return out


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", str(tp))


def _coerce(key: str, tp: Any, value: Any) -> Any:
    """Check/convert ``value`` to the field type ``tp``; ConfigError naming the key."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(key, arg, value)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{key}: invalid value {value!r}")
    if origin is tuple:
        (item_tp, _ellipsis) = typing.get_args(tp)
        if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                value = [value]
            else:
                raise ConfigError(f"{key}: expected a list of {_type_name(item_tp)}, "
                                  f"got {value!r}")
        return tuple(_coerce(key, item_tp, v) for v in value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return str(value)
        raise ConfigError(f"{key}: expected a string, got {value!r}")
    if tp is Any:
        return value
    raise TypeError(f"unsupported config field type {tp!r} for {key}")  # a bug, not user error


def apply_overrides(cfg: T, overrides: Mapping[str, Any] | None, *, source: str = "") -> T:
    """Return a copy of the dataclass ``cfg`` with ``overrides`` applied and validated.

    Args:
        cfg: a config dataclass instance.
        overrides: key -> value; keys must be fields of ``cfg``.
        source: where the overrides come from, for messages (``"E.yaml"``, ``"--set"``).

    Raises:
        ConfigError: unknown key (with the closest known key), wrong type, or a
            value the config's validation rejects.
    """
    if not overrides:
        return cfg
    hints = typing.get_type_hints(type(cfg))
    names = [f.name for f in dataclasses.fields(cfg)]
    changes: dict[str, Any] = {}
    where = f" (in {source})" if source else ""
    for key, value in overrides.items():
        if key not in hints or key not in names:
            close = difflib.get_close_matches(str(key), names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; known keys: {', '.join(names)}"
            raise ConfigError(f"unknown config key {key!r}{where}{hint}")
        changes[key] = _coerce(key, hints[key], value)
    return dataclasses.replace(cfg, **changes)


def config_to_dict(cfg: Any) -> dict[str, Any]:
    """A plain, YAML/JSON-serialisable dict of a config dataclass (tuples -> lists)."""
    def plain(v: Any) -> Any:
        return [plain(x) for x in v] if isinstance(v, (tuple, list)) else v
    return {f.name: plain(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}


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


def _is_setup_name(name: str) -> bool:
    return any(name.lower() == known.lower() for known in SETUP_NAMES)
