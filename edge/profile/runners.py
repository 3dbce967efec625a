"""The two timed backends behind one small interface, Polygraphy style.

Each runner runs one fixed input per call (``run()``) and records the call's
wall time in ``timings_ms``; the profiler only reads those lists. The torch
runner times with :func:`edge.models.summary.time_forward` (no-grad,
synchronised on CUDA); the ONNX Runtime runner is :class:`edge.runtime.OrtRunner`,
whose ``infer`` records its own timings (``session.run`` returns host arrays,
so a CUDA run is complete when it returns).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from edge.models.summary import time_forward
from edge.runtime import OrtRunner

__all__ = ["OrtFeedRunner", "TorchRunner"]


class TorchRunner:
    """Time ``model(rgb, second)`` one forward at a time.

    Args:
        model: the network in eval mode, on the device of ``inputs``.
        inputs: ``(rgb (1, 3, H, W), second (1, c, H, W))`` float32 tensors.

    Attributes:
        timings_ms: wall time of every :meth:`run`, milliseconds.
        providers: ``["torch-cpu"]`` or ``["torch-cuda"]`` (for the report).
    """

    def __init__(self, model: nn.Module, inputs: Sequence[torch.Tensor]) -> None:
        self.model = model
        self.inputs = tuple(inputs)
        self.timings_ms: list[float] = []
        self.providers = [f"torch-{self.inputs[0].device.type}"]

    def run(self) -> None:
        """One no-grad forward; appends its wall time (ms) to ``timings_ms``."""
        self.timings_ms.extend(time_forward(self.model, self.inputs, warmup=0, iters=1))


class OrtFeedRunner:
    """An :class:`OrtRunner` bound to one feed; its timings are the runner's own.

    Args:
        runner: the ONNX Runtime runner (session already created).
        feed: input name -> array, checked against the session's inputs once here.
    """

    def __init__(self, runner: OrtRunner, feed: Mapping[str, np.ndarray]) -> None:
        runner.check_feed(feed)
        self.runner = runner
        self.feed = dict(feed)

    @property
    def timings_ms(self) -> list[float]:
        return self.runner.timings_ms

    @property
    def providers(self) -> list[str]:
        return self.runner.providers

    def run(self) -> None:
        """One ``infer``; OrtRunner appends its wall time (ms) to ``timings_ms``."""
        self.runner.infer(self.feed)
