"""Training (``edge-train``): datasets, the training loop, initialisation, the smoke recipe.

Torch is needed by :mod:`edge.training.dataset`, :mod:`~edge.training.engine`,
:mod:`~edge.training.init` and :mod:`~edge.training.smoke`; names are
resolved lazily, so the torch-free :mod:`edge.training.splits` and
:mod:`edge.training.config` can be imported on a board without torch.

Public API: :func:`train`, :class:`TrainConfig`, :class:`SegmentationDataset`,
:func:`split_indices`, :func:`train_smoke_model`, :func:`cached_smoke_model`.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY: dict[str, str] = {
    "TrainConfig": "edge.training.config",
    "cache_root": "edge.training.config",
    "load_train_config": "edge.training.config",
    "split_overrides": "edge.training.config",
    "read_name_list": "edge.training.splits",
    "split_indices": "edge.training.splits",
    "Augment": "edge.training.dataset",
    "SegmentationDataset": "edge.training.dataset",
    "dataset_key": "edge.training.dataset",
    "load_backbone_weights": "edge.training.init",
    "load_init_checkpoint": "edge.training.init",
    "TrainResult": "edge.training.engine",
    "train": "edge.training.engine",
    "validate": "edge.training.engine",
    "SMOKE_RECIPE": "edge.training.smoke",
    "SmokeModel": "edge.training.smoke",
    "SmokeRecipe": "edge.training.smoke",
    "cached_smoke_model": "edge.training.smoke",
    "train_smoke_model": "edge.training.smoke",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'edge.training' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
