"""What a profile ran on: CPU/GPU model, cores, load, library versions, threads.

Tested by ``tests/cli/test_profile.py`` (the ``environment`` block of ``profile.json``).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

__all__ = ["cpu_isa", "cpu_model", "describe_environment", "int8_pairs_saturate", "load_average",
           "usable_cores"]

#: The x86 vector ISA flags that decide the CPU kernels ONNX Runtime and numba pick.
ISA_FLAGS = frozenset({"avx2", "avx512f", "avx512_vnni", "avx_vnni", "amx_int8"})

#: The flags of an x86 int8 dot product that accumulates uint8 x int8 in int32 (VNNI).
VNNI_FLAGS = frozenset({"avx512_vnni", "avx_vnni", "amx_int8"})

_X86 = frozenset({"x86_64", "amd64", "i386", "i686", "x86"})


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


def int8_pairs_saturate(machine: str | None = None, isa: list[str] | None = None) -> bool:
    """Whether ONNX Runtime's uint8 x int8 kernels may saturate on this CPU.

    On x86 without VNNI (AVX2 only) MLAS multiplies uint8 by int8 with
    ``vpmaddubsw``, which adds each pair of products in int16: 2 x 255 x 127
    = 64770 overflows it, and the sum saturates at 32767. ONNX Runtime's
    quantisation guide gives 7-bit weights (``reduce_range``) as the remedy.
    VNNI (``vpdpbusd``) accumulates in int32; ARM's dot products as well.
    Measured on an AVX2-only AMD EPYC (2026-12-23): the smoke model lost 1.09
    mIoU with 8-bit weights, 0.31 with 7-bit ones.

    Args:
        machine: ``platform.machine()`` (None: this one).
        isa: :func:`cpu_isa` flags (None: this CPU's).

    Returns:
        True on an x86 CPU whose flags are known and hold no VNNI flag; False
        elsewhere (VNNI, ARM, or flags unknown: not Linux).
    """
    machine = (platform.machine() if machine is None else machine).lower()
    flags = cpu_isa() if isa is None else isa
    return machine in _X86 and bool(flags) and not (set(flags) & VNNI_FLAGS)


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
