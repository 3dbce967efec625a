"""One training epoch: the optimiser, the learning-rate warm-up and the optimiser steps.

A step is the cross-entropy (void 255 ignored, optional class weights; weak
labels at ``weak_weight``: :func:`segmentation_loss`) of a batch, backward,
and one SGD (or AdamW) step at the scheduled rate, scaled during the warm-up
(:func:`warmup`). Under DDP the gradients are averaged by
``DistributedDataParallel`` and the logged loss is the mean over processes.
Tested by ``tests/training/test_epoch.py`` and ``tests/training/test_engine.py``.
"""

from __future__ import annotations

import contextlib
import math
import sys
from collections.abc import Iterator
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from edge.errors import ConfigError
from edge.training.dataset import WEAK
from edge.training.distributed import DistContext
from edge.training.train_config import TrainConfig

__all__ = ["freeze_bn", "make_optimizer", "segmentation_loss", "train_steps", "warmup"]


def freeze_bn(model: nn.Module) -> None:
    """Put every BatchNorm layer in eval mode (running statistics frozen)."""
    for m in model.modules():
        if isinstance(m, nn.modules.batchnorm._BatchNorm):
            m.eval()


def make_optimizer(params: Any, cfg: TrainConfig) -> torch.optim.Optimizer:
    """SGD (the paper's) or AdamW (``cfg.optimizer``) with the config's rate and decay."""
    if cfg.optimizer == "adamw":
        return torch.optim.AdamW(params, lr=cfg.lr, betas=(cfg.momentum, 0.999),
                                 weight_decay=cfg.weight_decay)
    return torch.optim.SGD(params, lr=cfg.lr, momentum=cfg.momentum,
                           weight_decay=cfg.weight_decay)


def segmentation_loss(logits: torch.Tensor, target: torch.Tensor,
                      weights: torch.Tensor | None = None, weak_weight: float = 0.0
                      ) -> torch.Tensor:
    """The weighted mean cross-entropy of a batch.

    Args:
        logits: (N, K, h, w) float scores.
        target: (N, h, w) int64: class ids, 255 void (no loss), ``WEAK + k`` a
            weak label of class ``k`` (:data:`edge.training.dataset.WEAK`).
        weights: (K,) class weights, or None (uniform).
        weak_weight: the loss weight of a weak label relative to a label.

    Returns:
        The scalar ``sum(w_i ce_i) / sum(w_i)``, ``w_i`` the class weight of
        pixel ``i``'s class times ``weak_weight`` for weak labels, 0 for void:
        with no weak labels, ``F.cross_entropy(..., weight, ignore_index=255)``.
    """
    weak = (target >= WEAK) & (target != 255)
    if weak_weight <= 0:
        return F.cross_entropy(logits, torch.where(weak, 255, target), weight=weights,
                               ignore_index=255)
    classes = torch.where(weak, target - WEAK, target)
    valid = classes != 255
    classes = torch.where(valid, classes, 0)
    ce = F.cross_entropy(logits, classes, reduction="none")
    w = weights[classes] if weights is not None else torch.ones_like(ce)
    w = w * valid * torch.where(weak, ce.new_tensor(weak_weight), ce.new_tensor(1.0))
    return (ce * w).sum() / w.sum().clamp_min(1e-12)


@contextlib.contextmanager
def warmup(optimizer: torch.optim.Optimizer, step: int, warmup_steps: int) -> Iterator[None]:
    """Scale the scheduled lr by ``(step + 1) / warmup_steps`` for one optimiser step.

    ``step`` counts the steps taken before this one (0-based, across epochs and
    resumes). The scheduler's own rate is restored afterwards, so ExponentialLR
    (chained, it multiplies the stored rate) and the checkpoints never see
    the warm-up factor.
    """
    if step >= warmup_steps:
        yield
        return
    scheduled = [group["lr"] for group in optimizer.param_groups]
    for group, lr in zip(optimizer.param_groups, scheduled):
        group["lr"] = lr * (step + 1) / warmup_steps
    try:
        yield
    finally:
        for group, lr in zip(optimizer.param_groups, scheduled):
            group["lr"] = lr


def train_steps(net: nn.Module, loader: Any, optimizer: torch.optim.Optimizer, *,
                cfg: TrainConfig, ctx: DistContext, device: torch.device,
                weights: torch.Tensor | None, epoch: int, first_step: int, steps: int,
                log: Any, progress: bool) -> list[float]:
    """The optimiser steps of epoch ``epoch`` (0-based): at most ``steps`` batches of ``loader``.

    Args:
        net: the network in training mode (DDP-wrapped under torchrun).
        loader: the training loader (its sampler set to the epoch).
        optimizer: the optimiser (its rate is the epoch's scheduled rate).
        cfg: the training config (warm-up, step logging, epochs).
        ctx: the process's place in the run; device: its device.
        weights: cross-entropy class weights, or None.
        epoch: the epoch index; first_step: optimiser steps taken before this epoch.
        steps: the steps of the epoch.
        log: the run's log (``write(record)``) for ``{"event": "step"}`` records.
        progress: a tqdm bar (rank 0).

    Returns:
        The loss of every step, averaged over processes.

    Raises:
        ConfigError: the loss became NaN or infinite (lower the rate).
    """
    lr = optimizer.param_groups[0]["lr"]
    bar = None
    if progress and ctx.main:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc=f"epoch {epoch + 1}/{cfg.epochs}",
                   unit="step", file=sys.stderr, leave=False)
    losses: list[float] = []
    global_step = first_step
    for step, (rgb, second, label) in enumerate(loader):
        if step >= steps:
            break
        rgb = rgb.to(device, non_blocking=True)
        second = second.to(device, non_blocking=True)
        label = label.to(device, non_blocking=True)
        loss = segmentation_loss(net(rgb, second), label, weights, cfg.weak_weight)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        with warmup(optimizer, global_step, cfg.warmup_steps):
            optimizer.step()
        value = ctx.mean(loss)
        if not math.isfinite(value):
            raise ConfigError(f"the loss became {value} at epoch {epoch + 1}, step "
                              f"{step + 1}; lower lr (now {lr:g})")
        losses.append(value)
        global_step += 1
        if cfg.log_every and global_step % cfg.log_every == 0:
            log.write({"event": "step", "epoch": epoch + 1, "step": global_step,
                       "loss": value, "lr": lr})
        if bar is not None:
            bar.set_postfix(loss=f"{value:.4f}")
            bar.update(1)
    if bar is not None:
        bar.close()
    return losses
