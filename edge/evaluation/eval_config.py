"""Options of an evaluation run: the frozen :class:`EvalConfig` (``edge-eval --set``).

Tested by ``tests/cli/test_eval.py`` (``--set`` keys, an unknown one).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from edge.errors import ConfigError
from edge.metadata import parse_decision, parse_outline
from edge.overrides import apply_overrides

__all__ = ["RESOLUTIONS", "EvalConfig", "load_eval_config"]

RESOLUTIONS = ("auto", "network", "source")


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """How a model is evaluated on a labelled set.

    Attributes:
        batch: frames per inference call (an ONNX model with a static batch
            dimension uses its own; the last batch is padded).
        threads: intra-op threads of torch / ONNX Runtime (0 = library default).
        device: torch device for checkpoints: ``auto``, ``cpu``, ``cuda``, ``cuda:1``.
        providers: ONNX Runtime execution providers, in order (empty = the
            runtime's preference, TensorRT > CUDA > CPU).
        fp16, engine_cache, timing_cache, int8_table, device_id: ONNX Runtime
            TensorRT / CUDA provider options (``edge.runtime.resolve_providers``;
            empty strings: unset); recorded in metrics.json's ``model`` entry.
        bins: probability levels of the AP histograms (thresholds k / bins).
        resolution: where pixels are compared: ``network`` (labels resized to
            the network input with nearest neighbour, the paper's protocol on
            GMRP), ``source`` (probabilities upsampled bilinearly to the
            label's resolution; the KITTI protocol) or ``auto`` (source for
            KITTI, network otherwise).
        overlays: number of frames drawn as overlay PNGs (0 = none).
        kitti_bev: on KITTI, also evaluate in bird's-eye view.
        delta: the disparity transformation's pinned delta, pixels (use the
            training run's value).
        roll: fixed-rig roll, radians (None = fitted per frame).
        second_modality: the modality the data is expected to feed; empty =
            the model's. A value that differs from the model's is an error
            (a guard for scripts that evaluate several models).
        limit: evaluate only the first N frames (0 = all).
        frame_list: file naming the frames to evaluate, one per line (a split file).
        decision: how pixels get their class (:func:`edge.metadata.decision_point`):
            ``model`` (the model's operating point, argmax without one), ``argmax``,
            or an anomaly probability threshold (``0.8``). Curves and AP do not
            depend on it.
        outline: how a model's anomaly outlines are drawn
            (:func:`edge.metadata.decision_outline`): ``model`` (cut by colour
            where the model has an ``outline_prob``, at it), ``colour``, ``none``.
            The curves and AP stay those of the probabilities.
    """

    batch: int = 1
    threads: int = 0
    device: str = "auto"
    providers: tuple[str, ...] = ()
    fp16: bool = False
    engine_cache: str = ""
    timing_cache: str = ""
    int8_table: str = ""
    device_id: int = 0
    bins: int = 1000
    resolution: str = "auto"
    overlays: int = 4
    kitti_bev: bool = True
    delta: float = 30.0
    roll: float | None = None
    second_modality: str = ""
    limit: int = 0
    frame_list: str = ""
    decision: str = "model"
    outline: str = "model"

    def __post_init__(self) -> None:
        if self.batch < 1:
            raise ConfigError(f"batch: must be >= 1, got {self.batch}")
        for key in ("threads", "overlays", "limit"):
            if getattr(self, key) < 0:
                raise ConfigError(f"{key}: must be >= 0, got {getattr(self, key)}")
        if self.bins < 2:
            raise ConfigError(f"bins: need at least 2 probability levels, got {self.bins}")
        if self.resolution not in RESOLUTIONS:
            raise ConfigError(f"resolution: {self.resolution!r} is not one of "
                              f"{', '.join(RESOLUTIONS)}")
        if self.delta < 0:
            raise ConfigError(f"delta: must be >= 0 pixels, got {self.delta}")
        parse_decision(self.decision)
        parse_outline(self.outline)


def provider_options(cfg: EvalConfig) -> dict[str, Any]:
    """The provider-option keys of ``cfg`` as ``resolve_providers`` keyword arguments."""
    out: dict[str, Any] = {"fp16": cfg.fp16, "device_id": cfg.device_id}
    for key in ("engine_cache", "timing_cache", "int8_table"):
        if getattr(cfg, key):
            out[key] = getattr(cfg, key)
    return out


def load_eval_config(overrides: Mapping[str, Any] | None = None,
                     base: EvalConfig | None = None) -> EvalConfig:
    """EvalConfig defaults (or ``base``) with ``--set`` overrides; unknown keys are named."""
    return apply_overrides(base or EvalConfig(), overrides, source="--set")
