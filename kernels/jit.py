"""Numba start-up for the geometry kernels: cache directory and device choice.

Every geometry kernel is ``@njit(cache=True)``: numba writes the machine
code of each compiled signature to a cache directory and later processes
load it instead of compiling (seconds -> milliseconds). Where that cache
lives is decided **when a kernel module is imported** (numba binds a cache
locator to each function at decoration time):

- ``DFM_EDGE_NUMBA_CACHE=/path`` in the environment: applied when this module
  is first imported (every kernel module imports it before numba), whether
  or not numba itself was imported already. ``NUMBA_CACHE_DIR``, numba's own
  variable, wins if both are set.
- :func:`configure_cache` (``kernels.configure_cache(path)``): the same from
  code; it must run before the first use of a geometry kernel. Called after a
  kernel module was imported with another cache directory it raises
  ``RuntimeError`` (the already decorated kernels would keep the old one).
- Neither: numba's default, ``__pycache__`` beside the kernel sources (or a
  per-user fallback directory when that is read-only, as on some boards).

This module imports numba only inside functions, so ``import kernels.jit``
is cheap. CUDA is probed lazily by :func:`cuda_available` and the CUDA
kernels module is imported only when a CUDA device is used;
:func:`numba_info` reports all of it (``edge-kernels info``).

Tested by ``tests/kernels/test_jit.py`` and ``tests/kernels/test_precompile.py``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

__all__ = [
    "CACHE_ENV",
    "GEOMETRY_MODULES",
    "cache_dir",
    "configure_cache",
    "cuda_available",
    "numba_info",
    "resolve_device",
]

CACHE_ENV = "DFM_EDGE_NUMBA_CACHE"
# modules whose kernels bind the cache directory at import
GEOMETRY_MODULES = ("kernels.transform.cpu", "kernels.modalities_cpu", "kernels.transform.cuda",
                    "kernels.transform.cuda_line", "kernels.transform.cuda_buffers")

_cuda_state: bool | None = None


def _set_numba_cache_dir(path: str) -> None:
    os.environ["NUMBA_CACHE_DIR"] = path
    numba_config = sys.modules.get("numba.core.config")
    if numba_config is not None:
        numba_config.CACHE_DIR = path


def _apply_environment() -> None:
    path = os.environ.get(CACHE_ENV)
    if path and not os.environ.get("NUMBA_CACHE_DIR"):
        _set_numba_cache_dir(str(Path(path).expanduser().resolve()))


def cache_dir() -> Path | None:
    """The numba cache directory in effect, or None for numba's default (``__pycache__``)."""
    numba_config = sys.modules.get("numba.core.config")
    value = numba_config.CACHE_DIR if numba_config is not None else os.environ.get(
        "NUMBA_CACHE_DIR", "")
    return Path(value) if value else None


def configure_cache(path: str | os.PathLike[str]) -> Path:
    """Make numba cache the geometry kernels under ``path``.

    Call it before the first use of ``kernels.transform_disparity`` or any
    other geometry kernel (or set ``DFM_EDGE_NUMBA_CACHE`` instead). The
    directory is created if needed.

    Args:
        path: directory for numba's cache files (``*.nbi``, ``*.nbc``).

    Returns:
        The resolved directory.

    Raises:
        RuntimeError: a geometry kernel module is already imported with a
            different cache directory (its kernels would not follow).
        OSError: the directory cannot be created.
    """
    target = Path(path).expanduser().resolve()
    loaded = [name for name in GEOMETRY_MODULES if name in sys.modules]
    current = cache_dir()
    if loaded and (current is None or current.resolve() != target):
        raise RuntimeError(
            f"configure_cache({str(target)!r}) came too late: {', '.join(loaded)} already "
            f"bound numba's cache to {str(current) if current else '__pycache__'}; call it "
            f"before the first kernel use or set {CACHE_ENV} in the environment"
        )
    target.mkdir(parents=True, exist_ok=True)
    _set_numba_cache_dir(str(target))
    return target


def cuda_available() -> bool:
    """True when numba sees a usable CUDA GPU (or the CUDA simulator is enabled).

    The first call imports ``numba.cuda`` and probes the driver once; the
    answer is cached for the process.
    """
    global _cuda_state
    if _cuda_state is None:
        try:
            from numba import cuda

            _cuda_state = bool(cuda.is_available())
        except Exception:  # noqa: BLE001 - any driver/import failure means "no CUDA"
            _cuda_state = False
    return _cuda_state


def numba_info() -> dict[str, Any]:
    """What the geometry kernels run with on this machine (``edge-kernels info``).

    Imports numba and, the first time, probes CUDA (:func:`cuda_available`).

    Returns:
        ``{"numba": version, "threads": NUMBA_NUM_THREADS, "threading_layer":
        the requested layer, "cache_dir": str or None (numba's default
        ``__pycache__``), "cache_env": $DFM_EDGE_NUMBA_CACHE or None,
        "cuda_available": bool, "cuda_simulator": NUMBA_ENABLE_CUDASIM=1,
        "cuda_device": the GPU's name, or None without CUDA and under the
        simulator (which has no device name)}``.
    """
    import numba

    cuda = cuda_available()
    device = None
    if cuda:
        from numba import cuda as numba_cuda

        current = getattr(numba_cuda, "get_current_device", None)    # absent in the simulator
        name = current().name if current is not None else None
        device = name.decode() if isinstance(name, bytes) else name
    cache = cache_dir()
    return {
        "numba": numba.__version__,
        "threads": numba.config.NUMBA_NUM_THREADS,
        "threading_layer": numba.config.THREADING_LAYER,
        "cache_dir": str(cache) if cache else None,
        "cache_env": os.environ.get(CACHE_ENV),
        "cuda_available": cuda,
        "cuda_simulator": os.environ.get("NUMBA_ENABLE_CUDASIM", "0") == "1",
        "cuda_device": device,
    }


def resolve_device(device: str) -> str:
    """Map ``"auto" | "cpu" | "cuda"`` to the backend to use.

    Raises:
        ValueError: unknown device name, or ``"cuda"`` without a CUDA device.
    """
    if device == "auto":
        return "cuda" if cuda_available() else "cpu"
    if device == "cpu":
        return "cpu"
    if device == "cuda":
        if not cuda_available():
            raise ValueError(
                "device='cuda' but numba sees no CUDA GPU; use device='cpu' or 'auto' "
                "(or NUMBA_ENABLE_CUDASIM=1 for the simulator)"
            )
        return "cuda"
    raise ValueError(f"device={device!r} is not one of 'auto', 'cpu', 'cuda'")


_apply_environment()
