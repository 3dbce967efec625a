"""Tiny synthetic datasets for the training and evaluation tests."""

from __future__ import annotations

from pathlib import Path

from edge.data.synthetic import SceneConfig, write_dataset
from tests.helpers.tiny import H, W

#: ModelConfig overrides of the tiny E the training tests train (64 x 96 input).
TINY_TRAIN_MODEL = {"depth": 18, "dfm_groups": 8, "input_height": H, "input_width": W}


def write_tiny_dataset(path: Path, count: int, seed: int) -> Path:
    """``count`` synthetic scenes of H x W (the tiny input size) in the synthetic layout."""
    write_dataset(path, SceneConfig(height=H, width=W), count, seed)
    return path
