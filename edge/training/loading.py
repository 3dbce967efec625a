"""The data of a training run: the split, the datasets, their cache, the sampler and loader.

Several training folders (``edge-train --data A --data B``) train as one set:
each folder is split on its own (``val_fraction``), read and cached as its own
part. The training frames go through a ``DistributedSampler`` (one replica in a
single process, so shuffling is seeded identically; each process reads its
shard under ``torchrun``). With ``cache`` the network inputs of every
training and validation frame are computed once before training, each
process taking a shard (:func:`fill_cache`), into
``cache_dir`` or ``$DFM_EDGE_CACHE/datasets``. Tested by
``tests/training/test_engine.py``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from torch.utils.data import DataLoader, DistributedSampler

from edge.data.splits import read_name_list, split_indices
from edge.errors import ConfigError
from edge.metadata import ModelMetadata
from edge.training.dataset import Augment, ConcatSamples, SegmentationDataset
from edge.training.distributed import DistContext
from edge.training.train_config import TrainConfig
from kernels.cache import cache_root

__all__ = ["TrainData", "fill_cache", "load_data"]


@dataclasses.dataclass
class TrainData:
    """What the epochs read.

    Attributes:
        train, val: the training and validation samples, one part per dataset
            folder (val None without one).
        sampler: the training sampler (``set_epoch`` before each epoch).
        loader: the training loader (``batch_size`` per process).
        options: the ``kernels.DTOptions`` of the second modality.
        layout: the training folders' reader layouts (``+``-joined when they differ).
    """

    train: ConcatSamples
    val: ConcatSamples | None
    sampler: DistributedSampler
    loader: DataLoader
    options: Any
    layout: str


def _parts(cfg: TrainConfig, frames: Sequence[Any], val_frames: Sequence[Any]
           ) -> tuple[list[tuple[Any, list[int]]], list[tuple[Any, list[int]]]]:
    """(reader, training indices) per training folder and (reader, validation indices)
    per validation part.

    With ``val_frames`` every frame of them validates (or the ``val_list`` frames
    of the one validation folder); without, ``val_fraction`` (seeded) holds out
    that share of each training folder, or the name lists split the one folder.
    """
    if (len(frames) > 1 or len(val_frames) > 1) and (cfg.train_list or cfg.val_list):
        raise ConfigError("train_list / val_list name the frames of one folder; with "
                          "several --data or --val-data folders use val_fraction or "
                          "whole folders")
    train_list = read_name_list(cfg.train_list) if cfg.train_list else None
    val_list = read_name_list(cfg.val_list) if cfg.val_list else None
    if val_frames:
        train = [(f, split_indices(f.names, train_list=train_list)[0]) for f in frames]
        val = [(f, split_indices(f.names, val_list=val_list)[1] if val_list else
                list(range(len(f)))) for f in val_frames]
        return train, [(f, idx) for f, idx in val if idx]
    train, val = [], []
    for f in frames:
        train_idx, val_idx = split_indices(f.names, val_fraction=cfg.val_fraction,
                                           seed=cfg.seed, train_list=train_list,
                                           val_list=val_list)
        train.append((f, train_idx))
        if val_idx:
            val.append((f, val_idx))
    return train, val


def load_data(cfg: TrainConfig, meta: ModelMetadata, frames: Sequence[Any],
              val_frames: Sequence[Any], ctx: DistContext, device: torch.device,
              progress: bool) -> TrainData:
    """The datasets (cached when ``cfg.cache``), the sampler and the loader of a run.

    Args:
        cfg: the training config.
        meta: the model's metadata (modality, normalisation, input size).
        frames: the training readers, one per dataset folder; val_frames: the
            validation readers, or none to split each training folder
            (``val_fraction``; ``val_list`` with one folder).
        ctx: the process's place in the run; device: its device.
        progress: a tqdm bar while the cache fills (rank 0).
    """
    from edge._kernels import kernels

    train_parts, val_parts = _parts(cfg, frames, val_frames)
    options = kernels.DTOptions(delta=cfg.delta)
    cache = (Path(cfg.cache_dir) if cfg.cache_dir else cache_root() / "datasets") \
        if cfg.cache else None
    train = [SegmentationDataset(f, meta, indices=idx, options=options, roll=cfg.roll,
                                 cache_dir=cache, augment=Augment(cfg.crop, cfg.flip),
                                 seed=cfg.seed, stream=k, weak=cfg.weak_weight > 0)
             for k, (f, idx) in enumerate(train_parts)]
    val = [SegmentationDataset(f, meta, indices=idx, options=options, roll=cfg.roll,
                               cache_dir=cache) for f, idx in val_parts]
    if cache is not None:
        fill_cache(train + val, ctx, progress)
    train_ds = ConcatSamples(train)
    val_ds = ConcatSamples(val) if val else None

    sampler = DistributedSampler(train_ds, num_replicas=ctx.world_size, rank=ctx.rank,
                                 shuffle=cfg.shuffle, seed=cfg.seed, drop_last=False)
    per_rank = math.ceil(len(train_ds) / ctx.world_size)
    loader = DataLoader(train_ds, batch_size=cfg.batch_size, sampler=sampler,
                        num_workers=cfg.workers, drop_last=per_rank >= cfg.batch_size,
                        pin_memory=device.type == "cuda")
    layout = "+".join(dict.fromkeys(f.layout for f in frames))
    return TrainData(train_ds, val_ds, sampler, loader, options, layout)


def fill_cache(datasets: list[SegmentationDataset], ctx: DistContext, progress: bool) -> None:
    """Compute the cached inputs once, each process taking a shard, before training."""
    todo = [(ds, i) for ds in datasets for i in sorted(set(ds.indices))]
    mine = todo[ctx.rank::ctx.world_size]
    bar = None
    if progress and ctx.main and mine:
        from tqdm import tqdm

        bar = tqdm(total=len(mine), desc="inputs", unit="frame", file=sys.stderr, leave=False)
    for ds, i in mine:
        ds.sample(i)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    ctx.barrier()
