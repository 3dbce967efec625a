"""What a profile ran on: CPU/GPU model, cores, load, library versions, threads.

Tested by ``tests/cli/test_profile.py`` (the ``environment`` block of ``profile.json``).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

__all__ = ["cpu_isa", "cpu_model", "describe_environment", "load_average", "usable_cores"]

#: The x86 vector ISA flags that decide the CPU kernels ONNX Runtime and numba pick.
ISA_FLAGS = frozenset({"avx2", "avx512f", "avx512_vnni", "avx_vnni", "amx_int8"})


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8",
                                                    errors="replace").splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def cpu_isa() -> list[str]:
    """The CPU's vector ISA flags of :data:`ISA_FLAGS` (``/proc/cpuinfo``), sorted;
    empty where unknown (not Linux, or an ARM board: its NEON needs no flag here)."""
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return []
    for line in text.splitlines():
        if line.startswith("flags"):
            return sorted(set(line.split(":", 1)[1].split()) & ISA_FLAGS)
    return []


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def load_average() -> float | None:
    """The 1-minute load average, or None where the OS has none."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


def describe_environment(device: str, *, ort: bool) -> dict[str, Any]:
    """The environment block of the report.

    Args:
        device: ``cpu`` or ``cuda``.
        ort: include onnxruntime (and onnx) versions and providers.
    """
    import numpy
    import torch

    env: dict[str, Any] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "cpu": cpu_model(),
        "cpu_isa": cpu_isa(),
        "cpu_count": os.cpu_count(),
        "usable_cores": usable_cores(),
        "load_average_start": load_average(),
        "numpy": numpy.__version__,
        "torch": torch.__version__,
        "torch_threads": torch.get_num_threads(),
        "device": device,
        "gpu": None,
        "cuda": None,
    }
    if device == "cuda":
        env["gpu"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
        env["cuda"] = torch.version.cuda
    if ort:
        import onnx
        import onnxruntime

        env["onnx"] = onnx.__version__
        env["onnxruntime"] = onnxruntime.__version__
        env["onnxruntime_available_providers"] = list(onnxruntime.get_available_providers())
    return env
