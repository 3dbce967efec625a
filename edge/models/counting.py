"""Static cost of a forward pass: MACs, bytes moved and activation memory, per part.

A ``TorchDispatchMode`` sees every aten op of one forward (and the custom op
``dfm::dynamic_channelwise_conv`` as one opaque op). Per op it records

- MACs: torch's own FLOP formulas (``torch.utils.flop_counter``) / 2, and
  N*C*H*W*K*K for the dynamic channel-wise conv;
- bytes moved: bytes of the tensor inputs read plus the outputs written
  (views and in-place results that allocate nothing count no output);
- activation memory: bytes of the op outputs still alive, whose maximum over
  the pass is the peak activation memory (parameters excluded).

Ops are attributed to the model's parts (``model.parts()``: each encoder,
each fusion point, the decoder) by forward hooks; the rest is ``other``.
"""

from __future__ import annotations

import dataclasses
import weakref
from collections.abc import Iterable, Mapping, Sequence

import torch
from torch import Tensor, nn
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_flatten
from torch.utils.flop_counter import flop_registry

from edge._kernels import kernels

__all__ = ["OpCount", "count_forward"]


@dataclasses.dataclass
class OpCount:
    """Costs of one part (or the whole model)."""

    macs: int = 0
    bytes_read: int = 0
    bytes_written: int = 0

    @property
    def bytes_moved(self) -> int:
        return self.bytes_read + self.bytes_written

    def add(self, other: OpCount) -> None:
        self.macs += other.macs
        self.bytes_read += other.bytes_read
        self.bytes_written += other.bytes_written

    @classmethod
    def sum(cls, counts: Iterable[OpCount]) -> OpCount:
        """A new count holding the sum of ``counts``."""
        tot = cls()
        for c in counts:
            tot.add(c)
        return tot


def _tensors(tree) -> list[Tensor]:
    return [t for t in tree_flatten(tree)[0] if isinstance(t, Tensor)]


class _Counter(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.stack: list[str] = ["other"]
        self.parts: dict[str, OpCount] = {}
        self.live = 0
        self.peak = 0
        kernels.dynamic_channelwise_conv  # noqa: B018 - importing it registers torch.ops.dfm
        self._dcconv = torch.ops.dfm.dynamic_channelwise_conv.default

    def _free(self, nbytes: int) -> None:
        self.live -= nbytes

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        part = self.parts.setdefault(self.stack[-1], OpCount())
        inputs = _tensors((args, kwargs))
        if func is self._dcconv:
            x = args[0]
            k = args[2] if len(args) > 2 else kwargs.get("kernel_size", 3)
            part.macs += x.numel() * k * k
        else:
            formula = flop_registry.get(func._overloadpacket)
            if formula is not None:
                part.macs += int(formula(*args, **kwargs, out_val=out)) // 2
        if func.is_view:
            return out
        in_ptrs = {t.untyped_storage().data_ptr() for t in inputs}
        part.bytes_read += sum(t.numel() * t.element_size() for t in inputs)
        for t in _tensors(out):
            if t.untyped_storage().data_ptr() in in_ptrs:
                continue  # in-place / aliasing result: nothing allocated
            nbytes = t.numel() * t.element_size()
            part.bytes_written += nbytes
            self.live += nbytes
            self.peak = max(self.peak, self.live)
            weakref.finalize(t, self._free, nbytes)
        return out


@dataclasses.dataclass
class ForwardCount:
    """Result of :func:`count_forward`."""

    parts: dict[str, OpCount]
    peak_activation_bytes: int

    @property
    def total(self) -> OpCount:
        return OpCount.sum(self.parts.values())


def count_forward(model: nn.Module, inputs: Sequence[Tensor],
                  parts: Mapping[str, Sequence[nn.Module]] | None = None) -> ForwardCount:
    """Run one no-grad forward of ``model(*inputs)`` and count its costs.

    Args:
        model: the network.
        inputs: its positional inputs.
        parts: name -> modules whose ops are attributed to that name
            (default ``model.parts()`` when the model defines it).

    Returns:
        Per-part :class:`OpCount` and the peak activation memory in bytes.
    """
    if parts is None:
        parts = model.parts() if hasattr(model, "parts") else {}
    counter = _Counter()

    def enter(name: str):
        def hook(_module, _args) -> None:
            counter.stack.append(name)
        return hook

    def leave(_module, _args, _out) -> None:
        counter.stack.pop()

    handles = []
    for name, modules in parts.items():
        for m in modules:
            handles.append(m.register_forward_pre_hook(enter(name)))
            handles.append(m.register_forward_hook(leave))
    try:
        with torch.no_grad(), counter:
            out = model(*inputs)
        del out
    finally:
        for h in handles:
            h.remove()
    return ForwardCount(parts=counter.parts, peak_activation_bytes=counter.peak)
