"""Ahead-of-time compilation of the geometry kernels (``edge-kernels precompile``).

Running every public geometry function once on a small float32 frame makes
numba compile each kernel for exactly the signatures the pipeline uses
(float32 disparity and depth, float64 scalars) and write them to its cache
(see ``kernels/jit.py`` for where). A later process, e.g. the robot's
pipeline at boot, then loads machine code instead of compiling, so its first
frame pays no JIT.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from kernels import jit as _jit

__all__ = ["precompile"]


def _sample_frame() -> tuple[np.ndarray, Any]:
    """A 48x64 rolled ground plane with noise, an obstacle and holes (float32)."""
    from kernels.camera import Intrinsics

    h, w = 48, 64
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    roll = 0.03
    disp = -10.0 + 0.8 * (v * np.cos(roll) - u * np.sin(roll))
    disp += np.random.default_rng(0).normal(0.0, 0.3, disp.shape)
    disp[20:30, 30:40] = 12.0
    disp[::7, ::5] = 0.0
    disp = np.where(disp > 0.5, disp, 0.0).astype(np.float32)
    return disp, Intrinsics(fx=60.0, fy=60.0, cx=31.5, cy=23.5, baseline=0.5)


def _dispatchers() -> dict[str, list[str]]:
    from numba.core.registry import CPUDispatcher

    from kernels import modalities_cpu
    from kernels.transform import cpu, solver

    out: dict[str, list[str]] = {}
    for module in (cpu, solver, modalities_cpu):
        for name, obj in sorted(vars(module).items()):
            if isinstance(obj, CPUDispatcher) and obj.signatures:   # helpers inlined in
                out[f"{module.__name__}.{name}"] = [str(sig) for sig in obj.signatures]
    return out


def precompile(*, cuda: bool | None = None) -> dict[str, Any]:
    """Compile, or load from numba's cache, every geometry kernel.

    Also probes CUDA once (``kernels.cuda_available()``, ~0.2 s the first
    time), so a later ``device="auto"`` call pays nothing either.

    Args:
        cuda: True: also compile the CUDA kernels; None (default): when a
            CUDA device is available; False: CPU only.

    Returns:
        ``{"seconds": float, "cache_dir": str, "cuda": bool, "kernels":
        {qualified name: [signatures]}}`` for every kernel now ready (device
        helpers that were inlined into their callers are not listed).
    """
    from kernels.modalities import (
        MODALITY_CHANNELS,
        compute_modality,
        depth_to_disparity,
        disparity_to_depth,
    )
    from kernels.transform import transform_disparity, v_disparity

    start = time.perf_counter()
    disp, intr = _sample_frame()
    devices = ["cpu"]
    available = _jit.cuda_available()
    use_cuda = available if cuda is None else bool(cuda)
    if use_cuda:
        devices.append("cuda")
    for device in devices:
        dt = transform_disparity(disp, device=device)
        transform_disparity(disp, roll=0.03, device=device)
        transform_disparity(np.zeros_like(disp), device=device)      # degraded path
        for name in MODALITY_CHANNELS:
            compute_modality(name, disp, intr, device=device, dt=dt)
    disparity_to_depth(depth_to_disparity(disparity_to_depth(disp, intr), intr), intr)
    v_disparity(disp)
    cache = _jit.cache_dir()
    return {
        "seconds": time.perf_counter() - start,
        "cache_dir": str(cache) if cache else "__pycache__ beside the kernel sources",
        "cuda": use_cuda,
        "kernels": _dispatchers(),
    }
