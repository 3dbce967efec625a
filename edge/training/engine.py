"""``train``: the training loop of ``edge-train`` (torch; CPU, CUDA, torchrun + DDP).

One process trains with batches of ``batch_size``; under ``torchrun`` each of
the ``WORLD_SIZE`` processes wraps the model in
``torch.nn.parallel.DistributedDataParallel`` and reads its shard of every
epoch through a ``DistributedSampler`` (NCCL on CUDA, gloo on CPU), so a
step sees ``batch_size x WORLD_SIZE`` samples and the averaged gradient
equals one process's gradient on that global batch (exactly so with
BatchNorm frozen, ``freeze_bn``; otherwise each process normalises with its
own batch statistics, DDP's default). The single-process path uses the
same sampler with one replica, so shuffling is seeded identically.

Per epoch: SGD (or AdamW) steps on the cross-entropy (void 255 ignored,
optional class weights), ExponentialLR, validation with
:class:`edge.metrics.SegmentationMetrics` (each process takes a shard of
the validation frames; counts are summed across processes), then on rank
0 ``last.pt`` and, when the validation mIoU improved, ``best.pt``
(``edge.models.save_checkpoint`` with optimizer and scheduler state for
``--resume``) and one record in ``log.jsonl``.

Run folder: ``config.yaml`` (resolved model and train configs, data: the
training and validation folders as lists, the training folders' frame
counts, the cache folders,
initialisation, world size; written atomically at the start),
``log.jsonl`` (one JSON object per line: ``{"event": "epoch", ...}`` and,
with ``log_every``, ``{"event": "step", ...}``; an append-only log whose
every record is one complete line), ``last.pt``, ``best.pt`` and, at the
end, ``curve.png`` (training loss and validation IoU per epoch; needs
matplotlib, the ``[plot]`` extra).

Modules, one job each: :mod:`~edge.training.distributed` (the process
group, the device), :mod:`~edge.training.loading` (split, datasets, cache,
loader), :mod:`~edge.training.epoch` (the optimiser steps of one epoch),
:mod:`~edge.training.validation`, :mod:`~edge.training.run_folder` (the
files above); this module runs the epochs. Tested by
``tests/training/test_engine.py``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from edge.data.readers import open_dataset
from edge.errors import ConfigError, InputError
from edge.model_config import ModelConfig, backbone_name, load_model_config
from edge.models import build_model, model_metadata, read_checkpoint
from edge.overrides import config_to_dict
from edge.training.distributed import DistContext, select_device
from edge.training.epoch import freeze_bn, make_optimizer, train_steps
from edge.training.init import load_backbone_weights, load_init_checkpoint, shift_output_bias
from edge.training.loading import TrainData, load_data
from edge.training.run_folder import RunFolder
from edge.training.train_config import TrainConfig, load_train_config, split_overrides
from edge.training.validation import validate

__all__ = ["DistContext", "TrainResult", "train", "validate"]


@dataclasses.dataclass
class TrainResult:
    """What a training run produced (on every rank; files exist on rank 0).

    Attributes:
        run_dir: the run folder.
        last: ``last.pt``.
        best: ``best.pt`` (best validation mIoU), or None without validation.
        history: the epoch records of ``log.jsonl`` (this run's and a resumed run's).
        step_losses: the loss of every optimiser step of this invocation,
            averaged over processes.
        world_size: number of processes.
        init: what the initialisation loaded (backbone / official checkpoint / resume).
        seconds: wall time of the training loop.
        curve: ``curve.png`` (loss and validation IoU per epoch), or None
            without matplotlib and on ranks > 0.
    """

    run_dir: Path
    last: Path
    best: Path | None
    history: list[dict[str, Any]]
    step_losses: list[float]
    world_size: int
    init: dict[str, Any]
    seconds: float
    curve: Path | None = None

    def summary(self) -> dict[str, Any]:
        """The machine-readable summary (``edge-train --json``): files, the last epoch's
        record, the world size, the wall time (s)."""
        last = self.history[-1] if self.history else {}
        return {"run_dir": str(self.run_dir), "last": str(self.last),
                "best": str(self.best) if self.best else None,
                "epochs": last.get("epoch"), "train_loss": last.get("train_loss"),
                "val": last.get("val"), "world_size": self.world_size,
                "curve": str(self.curve) if self.curve else None,
                "seconds": round(self.seconds, 2)}

    def lines(self) -> list[str]:
        """Human-readable summary lines (what ``edge-train`` prints)."""
        epochs = self.history[-1].get("epoch") if self.history else None
        out = [f"trained {epochs} epoch(s) in {self.seconds:.0f} s on {self.world_size} "
               f"process(es); run folder {self.run_dir}"]
        best = max((r for r in self.history if r.get("val")),
                   key=lambda r: r["val"]["miou"] or -1, default=None)
        if best is not None:
            out.append(f"best val mIoU {best['val']['miou']:.2f} % at epoch {best['epoch']}: "
                       f"{self.best}")
        return out


def train(setup: str | os.PathLike[str] | Mapping[str, Any] | ModelConfig | None,
          data: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], *,
          out_dir: str | os.PathLike[str],
          val_data: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | None = None,
          layout: str = "auto",
          overrides: Mapping[str, Any] | None = None,
          resume: str | os.PathLike[str] | None = None,
          backbone_weights: str | os.PathLike[str] | None = None,
          init_checkpoint: str | os.PathLike[str] | None = None,
          device: str = "auto", progress: bool = True) -> TrainResult:
    """Train (or fine-tune, or resume) a network on a labelled dataset.

    Args:
        setup: setup name / YAML / config dict / ModelConfig; None with ``resume``.
        data: training dataset folder (GMRP, synthetic or KITTI road layout), or
            several (drives recorded and labelled one by one): they train as
            one set, each split and cached on its own.
        out_dir: the run folder (created).
        val_data: validation folder, or several (held-out drives); without it
            ``val_fraction`` splits each training folder (``val_list`` /
            ``train_list``: one training and at most one validation folder).
        layout: reader layout of all folders (``auto`` detects each).
        overrides: ``--set`` keys of ModelConfig and TrainConfig.
        resume: a ``last.pt`` / ``best.pt`` of an earlier run: weights,
            optimiser, scheduler and epoch continue (``epochs`` is the total).
        backbone_weights: torchvision-layout ImageNet ResNet weights for both encoders.
        init_checkpoint: an official RTFNet checkpoint (non-strict load).
        device: ``auto``, ``cpu``, ``cuda`` or ``cuda:N`` (torchrun: cuda = cuda:LOCAL_RANK).
        progress: tqdm bars on stderr (rank 0).

    Raises:
        ConfigError: bad or unknown keys, conflicting options.
        InputError: unreadable data / checkpoints, modality mismatch, no CUDA.
    """
    if resume is not None and (backbone_weights is not None or init_checkpoint is not None):
        raise ConfigError("--resume continues a run with its own weights; drop "
                          "--backbone-weights / --init-checkpoint")
    resume_ckpt = read_checkpoint(resume) if resume is not None else None
    if resume_ckpt is not None and "optimizer" not in resume_ckpt:
        raise InputError(f"{resume} holds no optimizer state (not written by edge-train); "
                         f"use --init-checkpoint to start from its weights")
    model_cfg, cfg = _resolve_configs(setup, overrides, resume_ckpt)
    if cfg.class_weights and len(cfg.class_weights) != model_cfg.num_classes:
        raise ConfigError(f"class_weights: {len(cfg.class_weights)} weight(s) for "
                          f"{model_cfg.num_classes} classes; give one per class")
    folders = _folders(data, "--data")
    val_folders = _folders(val_data, "--val-data") if val_data is not None else []
    frames = [open_dataset(d, layout) for d in folders]   # fail fast on bad data
    val_frames = [open_dataset(d, layout) for d in val_folders]
    dev = select_device(device)
    ctx = DistContext.from_env(dev.type)
    try:
        return _train(model_cfg, cfg, ctx, data=folders, frames=frames, val_data=val_folders,
                      val_frames=val_frames,
                      out_dir=Path(out_dir), resume=resume, resume_ckpt=resume_ckpt,
                      backbone_weights=backbone_weights, init_checkpoint=init_checkpoint,
                      device=dev, progress=progress)
    finally:
        ctx.close()


def _folders(data: Any, flag: str) -> list[str]:
    """A folder or several as a list of names; InputError when empty or a folder repeats
    (``flag``: the option named in the message)."""
    folders = [str(data)] if isinstance(data, (str, os.PathLike)) else [str(d) for d in data]
    if not folders:
        raise InputError(f"no dataset folder given; name one with {flag} DIR")
    seen: dict[Path, str] = {}
    for d in folders:
        key = Path(d).resolve()
        if key in seen:
            raise InputError(f"{flag} names {d} twice (also as {seen[key]}); give each "
                             f"folder once")
        seen[key] = d
    return folders


def _resolve_configs(setup: Any, overrides: Mapping[str, Any] | None,
                     resume_ckpt: dict | None) -> tuple[ModelConfig, TrainConfig]:
    model_over, train_over, _ = split_overrides(overrides)
    if resume_ckpt is not None:
        cfg = load_model_config(resume_ckpt["config"], model_over)
        named = str(setup) if setup is not None else None
        if named and not Path(named).suffix and named.lower() != cfg.setup.lower():
            raise ConfigError(f"--setup {named} does not match the resumed checkpoint's setup "
                              f"{cfg.setup!r}; omit --setup when resuming")
        return cfg, load_train_config(resume_ckpt.get("train_config"), train_over)
    if setup is None:
        raise ConfigError("name a setup (--setup E) or resume a run (--resume last.pt)")
    return load_model_config(setup, model_over), load_train_config(None, train_over)


def _build_model(model_cfg: ModelConfig, cfg: TrainConfig, ctx: DistContext, *,
                 resume: Any, resume_ckpt: dict | None, backbone_weights: Any,
                 init_checkpoint: Any, progress: bool) -> tuple[nn.Module, dict[str, Any]]:
    """The network with its initialisation (backbone weights, an official checkpoint, the
    output bias, or a resumed run's weights), and what was loaded (``TrainResult.init``)."""
    model = build_model(model_cfg)
    init: dict[str, Any] = {}
    if backbone_weights is not None:
        init["backbone_weights"] = load_backbone_weights(model, backbone_weights)
    if init_checkpoint is not None:
        report = load_init_checkpoint(model, init_checkpoint)
        init["init_checkpoint"] = {"path": str(init_checkpoint), "loaded": len(report.loaded),
                                   "missing": report.missing, "unexpected": report.unexpected,
                                   "mismatched": [k for k, _, _ in report.mismatched],
                                   "summary": report.describe()}
        if ctx.main and progress:
            print(f"edge-train: init checkpoint {init_checkpoint}: loaded "
                  f"{len(report.loaded)} tensors; not loaded: {report.describe()}",
                  file=sys.stderr)
    if cfg.head_bias and init_checkpoint is None and resume_ckpt is None:
        shift_output_bias(model, cfg.head_bias)
        init["head_bias"] = cfg.head_bias
    if resume_ckpt is not None:
        try:
            model.load_state_dict(resume_ckpt["model"], strict=True)
        except RuntimeError as exc:
            first = str(exc).strip().splitlines()[0][:160]
            raise InputError(f"cannot resume {resume}: the --set model keys change the "
                             f"network ({first}); resume without them") from None
        init["resume"] = {"path": str(resume), "epoch": int(resume_ckpt["epoch"])}
    return model, init


@dataclasses.dataclass
class _Run:
    """The state the epochs of one run share (``best_miou``, ``global_step``,
    ``history`` and ``step_losses`` advance with them)."""

    model: nn.Module
    net: nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: Any
    weights: torch.Tensor | None
    data: TrainData
    folder: RunFolder
    cfg: TrainConfig
    ctx: DistContext
    device: torch.device
    progress: bool
    val_name: str
    start_epoch: int = 0
    best_miou: float = -math.inf
    steps: int = 0
    global_step: int = 0
    history: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    step_losses: list[float] = dataclasses.field(default_factory=list)


def _optimiser(model: nn.Module, cfg: TrainConfig, ctx: DistContext, device: torch.device
               ) -> tuple[nn.Module, torch.optim.Optimizer, Any]:
    """Move the network to the device, wrap it in DDP under torchrun, and make the
    optimiser and ExponentialLR: (the network to train, optimiser, scheduler)."""
    model.to(device)
    net: nn.Module = model
    if ctx.distributed:
        net = nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None)
    optimizer = make_optimizer(model.parameters(), cfg)
    return net, optimizer, torch.optim.lr_scheduler.ExponentialLR(optimizer,
                                                                  gamma=cfg.lr_decay)


def _resume_state(run: _Run, resume_ckpt: dict) -> None:
    """Load a resumed run's optimiser and scheduler states, epoch and best mIoU."""
    run.optimizer.load_state_dict(resume_ckpt["optimizer"])
    run.scheduler.load_state_dict(resume_ckpt["scheduler"])
    run.start_epoch = int(resume_ckpt["epoch"])
    best = resume_ckpt.get("best_miou")
    run.best_miou = float(best) if best is not None else -math.inf


def _resolved_config(model_cfg: ModelConfig, run: _Run, *, data: Any, val_data: Any,
                     init: dict[str, Any]) -> dict[str, Any]:
    """What ``config.yaml`` holds: the resolved configs, data, initialisation, world size."""
    train_ds, val_ds = run.data.train, run.data.val
    return {
        "model": config_to_dict(model_cfg), "train": config_to_dict(run.cfg),
        "data": {"train": list(data), "val": list(val_data),
                 "layout": run.data.layout, "train_frames": len(train_ds),
                 "folder_frames": [len(p) for p in train_ds.parts],
                 "val_frames": len(val_ds) if val_ds else 0,
                 "cache": [str(d) for d in train_ds.cache_dirs] or None},
        "dt_options": dataclasses.asdict(run.data.options),
        "device": str(run.device), "world_size": run.ctx.world_size,
        "global_batch": run.cfg.batch_size * run.ctx.world_size, "init": init,
    }


def _train(model_cfg: ModelConfig, cfg: TrainConfig, ctx: DistContext, *, data: Any,
           frames: Any, val_data: Any, val_frames: Any, out_dir: Path, resume: Any,
           resume_ckpt: dict | None,
           backbone_weights: Any, init_checkpoint: Any, device: torch.device,
           progress: bool) -> TrainResult:
    if device.type == "cpu" and ctx.distributed:
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // ctx.world_size))
    torch.manual_seed(cfg.seed)
    model, init = _build_model(model_cfg, cfg, ctx, resume=resume, resume_ckpt=resume_ckpt,
                               backbone_weights=backbone_weights,
                               init_checkpoint=init_checkpoint, progress=progress)
    loaded = load_data(cfg, model_metadata(model_cfg), frames, val_frames, ctx, device,
                       progress)
    if cfg.operating_point and loaded.val is None:
        raise ConfigError("operating_point=true chooses the anomaly threshold on validation "
                          "labels; give --val-data DIR or --set val_fraction=0.1")
    if cfg.outline_point and model_metadata(model_cfg).anomaly_index is None:
        raise ConfigError(f"outline_point=true cuts anomalies; the model has "
                          f"{', '.join(model_cfg.class_names)}: leave it false")
    net, optimizer, scheduler = _optimiser(model, cfg, ctx, device)
    weights = torch.tensor(cfg.class_weights, dtype=torch.float32, device=device) \
        if cfg.class_weights else None
    run = _Run(model=model, net=net, optimizer=optimizer, scheduler=scheduler, weights=weights,
               data=loaded, folder=RunFolder(out_dir, ctx.main), cfg=cfg, ctx=ctx,
               device=device, progress=progress,
               val_name=", ".join(val_data or data))
    if resume_ckpt is not None:
        _resume_state(run, resume_ckpt)
    run.history = run.folder.history(run.start_epoch if resume_ckpt is not None else None)
    run.folder.write_config(_resolved_config(model_cfg, run, data=data, val_data=val_data,
                                             init=init))
    loader = loaded.loader
    run.steps = len(loader) if not cfg.steps_per_epoch else min(cfg.steps_per_epoch,
                                                                 len(loader))
    if run.steps == 0:
        raise InputError(f"{len(loaded.train)} training frame(s) make no batch of "
                         f"{cfg.batch_size} per process; lower batch_size")
    t_start = time.perf_counter()
    run.global_step = run.start_epoch * run.steps
    for epoch in range(run.start_epoch, cfg.epochs):
        _epoch(run, epoch)
    seconds = time.perf_counter() - t_start
    curve = run.folder.curve(run.history, title=f"{model_cfg.setup} ({backbone_name(model_cfg)}"
                                                f"), {len(loaded.train)} training frames")
    return TrainResult(run_dir=out_dir, last=run.folder.last,
                       best=run.folder.best if run.best_miou > -math.inf else None,
                       history=run.history, step_losses=run.step_losses,
                       world_size=ctx.world_size, init=init, seconds=seconds, curve=curve)


def _set_operating_point(model: torch.nn.Module, val_metrics: dict[str, Any]
                         ) -> dict[str, Any] | None:
    """Give the model's config the anomaly threshold of the best validation IoU
    (``ModelConfig.anomaly_prob``; saved with the checkpoint) and, where validation
    measured the colour outline (``best_outline``), its own (``outline_prob``). A
    threshold of 0 (every pixel anomaly) or no anomaly in the validation labels keeps
    the previous one.

    Returns:
        ``{"iou": percent, "threshold": t}`` chosen (with ``"outline"``: the same of
        the outline), or None.
    """
    net = getattr(model, "module", model)
    chosen: dict[str, Any] = {}
    for key, field, best in (("plain", "anomaly_prob",
                              val_metrics.get("best_threshold", {}).get("anomaly")),
                             ("outline", "outline_prob", val_metrics.get("best_outline"))):
        if not best or best["threshold"] is None or not 0 < best["threshold"] < 1:
            continue
        net.config = dataclasses.replace(net.config, **{field: float(best["threshold"])})
        chosen[key] = dict(best)
    if "plain" not in chosen:
        return None
    return {**chosen["plain"], **({"outline": chosen["outline"]} if "outline" in chosen else {})}


def _epoch(run: _Run, epoch: int) -> None:
    """Epoch ``epoch`` (0-based): the steps, ExponentialLR, validation (every ``val_every``
    epochs and the last), the checkpoints and the log record (module docstring)."""
    cfg, ctx = run.cfg, run.ctx
    t0 = time.perf_counter()
    run.net.train()
    if cfg.freeze_bn:
        freeze_bn(run.net)
    run.data.sampler.set_epoch(epoch)
    run.data.train.set_epoch(epoch)
    lr = run.optimizer.param_groups[0]["lr"]
    losses = train_steps(run.net, run.data.loader, run.optimizer, cfg=cfg, ctx=ctx,
                         device=run.device, weights=run.weights, epoch=epoch,
                         first_step=run.global_step, steps=run.steps, log=run.folder.log,
                         progress=run.progress)
    run.global_step += len(losses)
    run.step_losses += losses
    run.scheduler.step()
    record: dict[str, Any] = {"event": "epoch", "epoch": epoch + 1, "steps": len(losses),
                              "train_loss": float(np.mean(losses)), "lr": lr}
    val_metrics: dict[str, Any] = {}
    if run.data.val is not None and ((epoch + 1) % cfg.val_every == 0
                                     or epoch + 1 == cfg.epochs):
        val_metrics = validate(run.net, run.data.val, batch_size=cfg.batch_size,
                               device=run.device, ctx=ctx, dataset_name=run.val_name,
                               outline=cfg.outline_point)
        record["val"] = {k: val_metrics[k] for k in ("miou", "mfscore", "map")}
        record["val"]["classes"] = val_metrics["classes"]
        if cfg.operating_point:
            record["operating_point"] = _set_operating_point(run.model, val_metrics)
    improved = bool(val_metrics) and val_metrics["miou"] is not None and \
        val_metrics["miou"] > run.best_miou
    if improved:
        run.best_miou = float(val_metrics["miou"])
    record["best"] = improved
    record["seconds"] = round(time.perf_counter() - t0, 3)
    run.folder.save(run.model, run.optimizer, run.scheduler, cfg=cfg, epoch=epoch + 1,
                    metrics=val_metrics, improved=improved, best_miou=run.best_miou)
    run.folder.log.write(record)
    if ctx.main and run.progress:
        shown = f", val mIoU {val_metrics['miou']:.2f} %" if val_metrics.get("miou") \
            is not None else ""
        print(f"epoch {epoch + 1}/{cfg.epochs}: loss {record['train_loss']:.4f}"
              f"{shown} ({record['seconds']:.1f} s)", file=sys.stderr)
    run.history.append(record)
    ctx.barrier()
