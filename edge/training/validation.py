"""Validation inside training: the benchmark metrics of the network on the validation set.

The same :class:`edge.metrics.SegmentationMetrics` as ``edge-eval`` (BRIEF §9
dict, percent); under DDP each process takes a shard of the frames and the
counts are summed. Tested by ``tests/training/test_engine.py`` (validation
inside training = edge-eval of the saved checkpoint).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from edge.metrics import SegmentationMetrics
from edge.training.dataset import ConcatSamples, SegmentationDataset
from edge.training.distributed import DistContext

__all__ = ["validate"]


def validate(model: nn.Module, dataset: SegmentationDataset | ConcatSamples, *, batch_size: int,
             device: torch.device, ctx: DistContext | None = None, bins: int = 1000,
             dataset_name: str = "val") -> dict[str, Any]:
    """The benchmark metrics of ``model`` on ``dataset`` (BRIEF §9 dict, percent).

    Under DDP each process evaluates frames ``rank::world_size`` and the
    metric counts are summed, so every process returns the same dict.
    """
    ctx = ctx or DistContext()
    net = getattr(model, "module", model)
    was_training = net.training
    net.eval()
    meta = dataset.meta
    metrics = SegmentationMetrics(meta.class_names, bins=bins)
    mine = list(range(ctx.rank, len(dataset), ctx.world_size))
    with torch.inference_mode():
        for start in range(0, len(mine), batch_size):
            items = [dataset[k] for k in mine[start:start + batch_size]]
            rgb = torch.stack([it[0] for it in items]).to(device)
            second = torch.stack([it[1] for it in items]).to(device)
            probs = torch.softmax(net(rgb, second).float(), dim=1).cpu().numpy()
            metrics.update(probs, torch.stack([it[2] for it in items]).numpy())
    ctx.all_sum(metrics.state_arrays())
    net.train(was_training)
    return metrics.result().to_json(setup=meta.setup, dataset=dataset_name,
                                    frames=len(dataset))
