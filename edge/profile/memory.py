"""Peak memory of loading a model and running its warm-up forwards.

What is reported (one number per setup and backend, with its ``kind``):

- ``rss_hwm`` (CPU, Linux): the process's resident-set high-water mark
  (``VmHWM`` of ``/proc/self/status``) during load + warm-up, minus the
  resident set (``VmRSS``) just before the load. The mark is reset first by
  writing ``5`` to ``/proc/self/clear_refs``. It covers the weights (torch:
  built in place; ONNX Runtime: the session's own copy and pre-packed
  weights) and the working memory of a forward (activations, arena,
  workspaces). Before the baseline is read, freed heap memory is returned
  to the OS (``gc.collect`` and glibc's ``malloc_trim``); memory an
  allocator still caches (e.g. an ONNX Runtime arena of an earlier session)
  can be reused without raising the mark, so for the later setups of a run
  the reading is a lower bound.
- ``torch_cuda_allocated`` (torch on CUDA): ``torch.cuda.max_memory_allocated``
  during load + warm-up minus ``torch.cuda.memory_allocated`` before it (the
  caching allocator's peak of live tensors, weights included).
- ``cuda_device_used`` (ONNX Runtime on CUDA): the drop of the device's free
  memory (``torch.cuda.mem_get_info``) over session creation + warm-up. It is
  device-wide, so other processes on the GPU show up in it.

Where a reading is impossible (no ``/proc``, no permission to reset the
mark) the value is None and ``note`` says why. Tested by
``tests/profile/test_profiler.py`` (an ``rss_hwm`` reading per setup).
"""

from __future__ import annotations

import ctypes
import dataclasses
import gc
from pathlib import Path
from types import TracebackType
from typing import Any

__all__ = ["MemoryProbe", "MemoryReading", "current_rss_bytes", "peak_rss_bytes"]

_STATUS = Path("/proc/self/status")
_CLEAR_REFS = Path("/proc/self/clear_refs")


@dataclasses.dataclass(frozen=True)
class MemoryReading:
    """A peak-memory reading: ``peak_bytes`` (None when unavailable) of ``kind``."""

    kind: str
    peak_bytes: int | None
    note: str = ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _status_kb(field: str) -> int | None:
    try:
        for line in _STATUS.read_text(encoding="ascii").splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def current_rss_bytes() -> int | None:
    """The process's resident set size in bytes (Linux), or None."""
    kb = _status_kb("VmRSS")
    return None if kb is None else kb * 1024


def peak_rss_bytes() -> int | None:
    """The process's resident-set high-water mark (``VmHWM``) in bytes (Linux), or None."""
    kb = _status_kb("VmHWM")
    return None if kb is None else kb * 1024


def _trim_heap() -> None:
    """Return freed heap pages to the OS (glibc ``malloc_trim``) so the baseline is honest."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def _reset_hwm() -> bool:
    try:
        _CLEAR_REFS.write_text("5", encoding="ascii")
    except OSError:
        return False
    return True


class MemoryProbe:
    """Context manager measuring the peak memory of what runs inside it.

    Args:
        device: ``cpu`` or ``cuda``.
        backend: ``torch`` or ``ort`` (selects the CUDA reading, see the module doc).

    After the block, :attr:`reading` holds the :class:`MemoryReading`;
    :attr:`baseline_bytes` is the resident set (CPU) the reading is taken above.
    """

    def __init__(self, device: str, backend: str) -> None:
        self.device, self.backend = device, backend
        self.reading = MemoryReading("none", None, "not measured")
        self._start = 0
        self._ok = True

    @property
    def baseline_bytes(self) -> int:
        return self._start

    def __enter__(self) -> MemoryProbe:
        if self.device == "cuda":
            import torch

            if self.backend == "torch":
                torch.cuda.synchronize()
                torch.cuda.reset_peak_memory_stats()
                self._start = torch.cuda.memory_allocated()
            elif torch.cuda.is_available():
                self._start = torch.cuda.mem_get_info()[0]
            else:
                self._ok = False
            return self
        _trim_heap()
        rss = current_rss_bytes()
        self._ok = rss is not None and _reset_hwm()
        self._start = rss or 0
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is not None:
            return None
        if self.device == "cuda":
            import torch

            if not self._ok:
                self.reading = MemoryReading("cuda_device_used", None,
                                             "torch has no CUDA here to read the device memory")
                return None
            torch.cuda.synchronize()
            if self.backend == "torch":
                peak = torch.cuda.max_memory_allocated() - self._start
                self.reading = MemoryReading("torch_cuda_allocated", max(peak, 0))
            else:
                used = self._start - torch.cuda.mem_get_info()[0]
                self.reading = MemoryReading("cuda_device_used", max(used, 0),
                                             "device-wide free-memory drop")
            return None
        hwm = _status_kb("VmHWM")
        if not self._ok or hwm is None:
            self.reading = MemoryReading("rss_hwm", None,
                                         "no /proc/self/status or clear_refs on this system")
        else:
            self.reading = MemoryReading("rss_hwm", max(hwm * 1024 - self._start, 0))
        return None
