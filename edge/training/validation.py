"""Validation inside training: the benchmark metrics of the network on the validation set.

The same :class:`edge.metrics.SegmentationMetrics` as ``edge-eval`` (BRIEF §9
dict, percent); under DDP each process takes a shard of the frames and the
counts are summed. Tested by ``tests/training/test_engine.py`` (validation
inside training = edge-eval of the saved checkpoint).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from edge.metrics import SegmentationMetrics
from edge.postprocess import class_map, colour_outline
from edge.training.dataset import ConcatSamples, SegmentationDataset
from edge.training.distributed import DistContext

__all__ = ["OUTLINE_GRID", "validate"]


#: The anomaly thresholds :func:`validate` tries with the colour outline.
OUTLINE_GRID = tuple(round(0.05 * k, 2) for k in range(2, 20))


def validate(model: nn.Module, dataset: SegmentationDataset | ConcatSamples, *, batch_size: int,
             device: torch.device, ctx: DistContext | None = None, bins: int = 1000,
             dataset_name: str = "val", outline: bool = False) -> dict[str, Any]:
    """The benchmark metrics of ``model`` on ``dataset`` (BRIEF §9 dict, percent).

    Under DDP each process evaluates frames ``rank::world_size`` and the
    metric counts are summed, so every process returns the same dict.

    With ``outline`` the dict also holds ``best_outline``: ``{"iou": percent,
    "threshold": t}``, the anomaly IoU of the colour outline
    (:func:`edge.postprocess.colour_outline`, on the network's grid and its
    de-normalised RGB input) at the best threshold of :data:`OUTLINE_GRID`; the
    threshold is None when no frame has an anomaly label or prediction. A
    threshold-by-threshold search, not a curve: the cut is no function of one
    pixel's probability.
    """
    ctx = ctx or DistContext()
    net = getattr(model, "module", model)
    was_training = net.training
    net.eval()
    meta = dataset.meta
    metrics = SegmentationMetrics(meta.class_names, bins=bins)
    anomaly = meta.anomaly_index if outline else None
    cuts = np.zeros((len(OUTLINE_GRID), 3), np.int64)  # tp, fp, fn per threshold
    mine = list(range(ctx.rank, len(dataset), ctx.world_size))
    with torch.inference_mode():
        for start in range(0, len(mine), batch_size):
            items = [dataset[k] for k in mine[start:start + batch_size]]
            rgb = torch.stack([it[0] for it in items]).to(device)
            second = torch.stack([it[1] for it in items]).to(device)
            probs = torch.softmax(net(rgb, second).float(), dim=1).cpu().numpy()
            labels = torch.stack([it[2] for it in items]).numpy()
            metrics.update(probs, labels)
            if anomaly is not None:
                _outline_counts(cuts, probs, labels, _images(rgb, meta), anomaly,
                                metrics.ignore_index)
    ctx.all_sum(metrics.state_arrays() + ([cuts] if anomaly is not None else []))
    net.train(was_training)
    out = metrics.result().to_json(setup=meta.setup, dataset=dataset_name,
                                   frames=len(dataset))
    if anomaly is not None:
        out["best_outline"] = _best_outline(cuts)
    return out


def _images(rgb: torch.Tensor, meta: Any) -> np.ndarray:
    """(N, H, W, 3) uint8 RGB of a normalised (N, 3, H, W) input batch."""
    mean = torch.tensor(meta.rgb_mean, device=rgb.device).view(1, 3, 1, 1)
    std = torch.tensor(meta.rgb_std, device=rgb.device).view(1, 3, 1, 1)
    x = (rgb.float() * std + mean).clamp(0, 1) * 255.0
    return np.ascontiguousarray(x.round().to(torch.uint8).permute(0, 2, 3, 1).cpu().numpy())


def _outline_counts(cuts: np.ndarray, probs: np.ndarray, labels: np.ndarray,
                    images: np.ndarray, anomaly: int, ignore: int) -> None:
    """Add the anomaly tp/fp/fn of the colour outline at each :data:`OUTLINE_GRID`
    threshold to ``cuts`` ((T, 3) int64); ``probs`` (N, K, H, W), ``labels`` (N, H, W)."""
    width = probs.shape[-1]
    for p, lab, img in zip(probs, labels, images, strict=True):
        valid, truth = lab != ignore, lab == anomaly
        for i, t in enumerate(OUTLINE_GRID):
            pred = colour_outline(class_map(p, (anomaly, t)), p, img, anomaly, width) == anomaly
            cuts[i] += ((pred & truth & valid).sum(), (pred & ~truth & valid).sum(),
                        (~pred & truth & valid).sum())


def _best_outline(cuts: np.ndarray) -> dict[str, Any]:
    """``{"iou": percent, "threshold": t}`` of the best row of ``cuts`` (tp, fp, fn)."""
    union = cuts.sum(axis=1)
    if not union.any():
        return {"iou": None, "threshold": None}
    iou = cuts[:, 0] / np.maximum(union, 1)
    best = int(np.argmax(iou))
    return {"iou": round(100.0 * float(iou[best]), 4), "threshold": OUTLINE_GRID[best]}
