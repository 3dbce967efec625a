"""Training hyper-parameters: the frozen :class:`TrainConfig` and the split of ``--set`` keys.

Defaults follow the paper and the official RTFNet code (SGD, lr 0.01,
momentum 0.9, weight decay 5e-4, ExponentialLR 0.95 per epoch, random flip
and RandomCrop(crop_rate=0.1), batch 2). ``--set key=value`` goes to
whichever of :class:`edge.model_config.ModelConfig` / :class:`TrainConfig`
defines the key (the two share no field names); an unknown key is a
ConfigError that names it and the closest known key.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from typing import Any

from edge.errors import ConfigError
from edge.model_config import ModelConfig
from edge.overrides import apply_overrides

__all__ = ["OPTIMIZERS", "TrainConfig", "load_train_config", "split_overrides"]

OPTIMIZERS = ("sgd", "adamw")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run besides the network and the data paths.

    Attributes:
        lr: initial learning rate.
        momentum: SGD momentum (AdamW: beta1).
        weight_decay: L2 weight decay (AdamW: decoupled decay).
        lr_decay: ExponentialLR gamma, applied once per epoch.
        warmup_steps: linear learning-rate warm-up over the first N optimiser
            steps (step k uses ``lr * k / N`` of the scheduled rate); 0 = off,
            as in the paper. From random weights with AdamW it keeps the first
            large, sign-like updates from driving output units of RTFNet's
            final ReLU dead.
        optimizer: ``sgd`` (the paper's) or ``adamw``.
        epochs: epochs to train (the total, counting those of a resumed run).
        batch_size: samples per step **per process** (global batch =
            batch_size x world size under torchrun).
        steps_per_epoch: cap on the optimiser steps of an epoch (0 = a full pass).
        crop: random crop (RTFNet's RandomCrop crop_rate): up to this fraction
            of the height / width is cut from each side, then the sample is
            resized back to the input size; 0 disables it.
        flip: random horizontal flip with probability 0.5.
        shuffle: shuffle the training set every epoch.
        seed: seeds the weights, the shuffling and the augmentation.
        workers: DataLoader worker processes per training process.
        class_weights: cross-entropy weight per class (empty = uniform).
        freeze_bn: keep BatchNorm layers in eval mode (running statistics
            frozen) while training: small batches, fine-tuning, DDP tests.
        val_fraction: with no validation set, hold out this fraction of the
            training folder (each folder, with several; seeded by ``seed``);
            0 = no validation.
        train_list, val_list: files listing frame names (one per line) that
            select the training / validation frames (the paper's split files;
            one training folder only).
        val_every: validate every N epochs (and always after the last).
        cache: cache the network inputs of every frame on disk (.npz).
        cache_dir: cache folder (default ``$DFM_EDGE_CACHE/datasets``, with
            ``$DFM_EDGE_CACHE`` defaulting to ``~/.cache/dfm-edge``).
        delta: the disparity transformation's pinned delta, pixels.
        roll: fixed-rig roll for the disparity transformation, radians
            (None = fitted per frame).
        log_every: also log a step record every N steps (0 = epochs only).
        head_bias: start-up shift of RTFNet's output BatchNorm bias
            (:func:`edge.training.init.shift_output_bias`), applied when the
            decoder starts from random weights (no init checkpoint, no
            resume); 0 = the official initialisation.
        save_last: write ``last.pt`` after every epoch (False: only after the
            last one; ``best.pt`` is written whenever validation improves).
        operating_point: at each validation, choose the anomaly probability
            threshold that maximises the anomaly IoU on the validation labels
            (:func:`edge.metrics.curves.max_iou`) and save it with the weights
            (``ModelConfig.anomaly_prob``: edge-export, edge-eval and edge-run apply
            it). Needs a validation set. Validation's own metrics stay argmax.
        outline_point: with ``operating_point``, also choose the threshold of
            the best validation anomaly IoU with the colour outline
            (:func:`edge.postprocess.colour_outline`, thresholds
            :data:`edge.training.validation.OUTLINE_GRID`) and save it
            (``ModelConfig.outline_prob``: edge-eval and edge-run then cut the
            model's anomalies by colour at it). Costs a GrabCut per anomaly
            component, frame and threshold at each validation.
        weak_weight: the loss weight of the weak labels (``edge-label``'s
            ``weak/``: the geometry's class where the labels are 255) relative
            to the labels; 0 = the 255 pixels are ignored (every training
            folder needs ``weak/`` otherwise).
    """

    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 5e-4
    lr_decay: float = 0.95
    warmup_steps: int = 0
    optimizer: str = "sgd"
    epochs: int = 100
    batch_size: int = 2
    steps_per_epoch: int = 0
    crop: float = 0.1
    flip: bool = True
    shuffle: bool = True
    seed: int = 0
    workers: int = 0
    class_weights: tuple[float, ...] = ()
    freeze_bn: bool = False
    val_fraction: float = 0.0
    train_list: str = ""
    val_list: str = ""
    val_every: int = 1
    cache: bool = True
    cache_dir: str = ""
    delta: float = 30.0
    roll: float | None = None
    log_every: int = 0
    save_last: bool = True
    head_bias: float = 0.0
    operating_point: bool = False
    outline_point: bool = False
    weak_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.lr <= 0:
            raise ConfigError(f"lr: must be > 0, got {self.lr}")
        if self.momentum < 0 or self.momentum >= 1:
            raise ConfigError(f"momentum: must be in [0, 1), got {self.momentum}")
        if self.weight_decay < 0:
            raise ConfigError(f"weight_decay: must be >= 0, got {self.weight_decay}")
        if not 0 < self.lr_decay <= 1:
            raise ConfigError(f"lr_decay: the per-epoch factor must be in (0, 1], got "
                              f"{self.lr_decay}")
        if self.warmup_steps < 0:
            raise ConfigError(f"warmup_steps: must be >= 0 (0 = no warm-up), got "
                              f"{self.warmup_steps}")
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(f"optimizer: {self.optimizer!r} is not one of "
                              f"{', '.join(OPTIMIZERS)}")
        for key in ("epochs", "batch_size", "val_every"):
            if getattr(self, key) < 1:
                raise ConfigError(f"{key}: must be >= 1, got {getattr(self, key)}")
        for key in ("steps_per_epoch", "workers", "log_every"):
            if getattr(self, key) < 0:
                raise ConfigError(f"{key}: must be >= 0, got {getattr(self, key)}")
        if not 0 <= self.crop < 0.5:
            raise ConfigError(f"crop: the fraction cut from each side must be in [0, 0.5), "
                              f"got {self.crop}")
        if not 0 <= self.val_fraction < 1:
            raise ConfigError(f"val_fraction: must be in [0, 1), got {self.val_fraction}")
        if any(w <= 0 for w in self.class_weights):
            raise ConfigError(f"class_weights: must all be > 0, got {list(self.class_weights)}")
        if self.delta < 0:
            raise ConfigError(f"delta: must be >= 0 pixels, got {self.delta}")
        if self.outline_point and not self.operating_point:
            raise ConfigError("outline_point: chooses a threshold with the operating point; "
                              "set operating_point=true too")
        if not 0 <= self.weak_weight <= 1:
            raise ConfigError(f"weak_weight: must be in [0, 1] (a fraction of a label's "
                              f"weight, e.g. 0.2), got {self.weak_weight}")


def _fields(cls: type) -> list[str]:
    return [f.name for f in dataclasses.fields(cls)]


def split_overrides(overrides: Mapping[str, Any] | None, *, extra: tuple[type, ...] = ()
                    ) -> tuple[dict[str, Any], dict[str, Any], list[dict[str, Any]]]:
    """Route ``--set`` keys to ModelConfig, TrainConfig (and any ``extra`` config classes).

    Returns:
        (model overrides, train overrides, [overrides of each ``extra`` class]).

    Raises:
        ConfigError: a key no config defines (naming the closest known key).
    """
    classes = (ModelConfig, TrainConfig, *extra)
    buckets: list[dict[str, Any]] = [{} for _ in classes]
    names = [_fields(c) for c in classes]
    for key, value in (overrides or {}).items():
        for bucket, known in zip(buckets, names):
            if key in known:
                bucket[key] = value
                break
        else:
            every = sorted({n for known in names for n in known})
            close = difflib.get_close_matches(str(key), every, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else \
                "; see edge-train --help for the keys"
            raise ConfigError(f"unknown --set key {key!r}{hint}")
    return buckets[0], buckets[1], buckets[2:]


def load_train_config(base: TrainConfig | Mapping[str, Any] | None = None,
                      overrides: Mapping[str, Any] | None = None) -> TrainConfig:
    """A TrainConfig from defaults, a saved dict (``config.yaml``, a checkpoint) and overrides."""
    cfg = TrainConfig()
    if isinstance(base, TrainConfig):
        cfg = base
    elif base:
        cfg = apply_overrides(cfg, base, source="saved train config")
    return apply_overrides(cfg, overrides, source="--set")

