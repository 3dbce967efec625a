"""edge/training/epoch.py: the learning-rate warm-up of the optimiser steps."""

from __future__ import annotations

import pytest
import torch

from edge.training.epoch import warmup


def test_warmup_scales_each_step_and_restores_the_scheduled_rate():
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=0.1)
    seen = []
    for step in range(6):
        with warmup(opt, step, 4):
            seen.append(opt.param_groups[0]["lr"])
        assert opt.param_groups[0]["lr"] == 0.1
    assert seen == pytest.approx([0.025, 0.05, 0.075, 0.1, 0.1, 0.1])


def test_the_step_loss_ignores_255_labels():
    """edge-label's ignore value: the loss of a step is the (weighted) cross-entropy of the
    labelled pixels only, against a numpy reference."""
    import numpy as np

    from edge.training.distributed import DistContext
    from edge.training.epoch import train_steps
    from edge.training.train_config import TrainConfig

    torch.manual_seed(0)

    class Net(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.conv = torch.nn.Conv2d(4, 3, 1)

        def forward(self, rgb, second):
            return self.conv(torch.cat([rgb, second], 1))

    net = Net()
    rgb, second = torch.randn(2, 3, 6, 8), torch.randn(2, 1, 6, 8)
    label = torch.randint(0, 3, (2, 6, 8))
    label[:, :3] = 255
    weights = torch.tensor([1.0, 1.0, 5.0])
    with torch.no_grad():
        logits = net(rgb, second).numpy().astype(np.float64)
    lab = label.numpy()
    keep = lab != 255
    logp = logits - np.log(np.exp(logits).sum(axis=1, keepdims=True))
    picked = np.take_along_axis(logp, np.where(keep, lab, 0)[:, None], axis=1)[:, 0]
    w = weights.numpy()[np.where(keep, lab, 0)]
    want = float(-(w * picked)[keep].sum() / w[keep].sum())
    opt = torch.optim.SGD(net.parameters(), lr=0.0)
    losses = train_steps(net, [(rgb, second, label)], opt, cfg=TrainConfig(epochs=1),
                         ctx=DistContext(), device=torch.device("cpu"), weights=weights,
                         epoch=0, first_step=0, steps=1, log=None, progress=False)
    assert losses == pytest.approx([want], rel=1e-5)


def test_weak_labels_weigh_in_at_weak_weight():
    """segmentation_loss against a numpy reference: WEAK + k is class k at weak_weight (times
    its class weight), 255 is nothing; weak_weight 0 ignores the weak labels."""
    import numpy as np
    import torch.nn.functional as F

    from edge.training.dataset import WEAK
    from edge.training.epoch import segmentation_loss

    torch.manual_seed(1)
    logits = torch.randn(2, 3, 5, 7, dtype=torch.float64)
    target = torch.randint(0, 3, (2, 5, 7))
    target[:, 0] = 255
    target[:, 1:3] = WEAK + torch.randint(0, 3, (2, 2, 7))
    weights = torch.tensor([1.0, 1.0, 5.0], dtype=torch.float64)
    t = target.numpy()
    weak = (t >= WEAK) & (t != 255)
    cls = np.where(weak, t - WEAK, t)
    keep = cls != 255
    cls = np.where(keep, cls, 0)
    lg = logits.numpy()
    logp = lg - np.log(np.exp(lg).sum(axis=1, keepdims=True))
    ce = -np.take_along_axis(logp, cls[:, None], axis=1)[:, 0]
    w = weights.numpy()[cls] * keep * np.where(weak, 0.2, 1.0)
    assert float(segmentation_loss(logits, target, weights, 0.2)) == pytest.approx(
        float((w * ce).sum() / w.sum()), rel=1e-12)
    hard = torch.where(torch.from_numpy(weak), 255, target)
    want = float(F.cross_entropy(logits, hard, weight=weights, ignore_index=255))
    assert float(segmentation_loss(logits, target, weights, 0.0)) == pytest.approx(want)
    assert float(segmentation_loss(logits, hard, weights, 0.2)) == pytest.approx(want)
