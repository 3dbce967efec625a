"""The geometry thread's share of the cores beside ONNX Runtime's threads (Linux nice values).

On a machine whose cores ONNX Runtime's intra-op threads already fill, the
threaded runner's geometry stage (stereo matching, DT, modality) competes
with them: at equal priority the kernel gives a geometry thread half of a
core whenever both want it, and every parallel ONNX Runtime op then waits
for its slowed straggler thread. A higher nice value lets the geometry
thread run mostly where inference leaves a core idle (its serial ops, the
gaps between frames). Linux gives each thread its own nice value
(``setpriority(PRIO_PROCESS, tid)``), and threads a thread starts inherit
it; raising one's own nice value needs no privilege. On other systems the
call changes nothing (there it would apply to the whole process).

Tested by ``tests/pipeline/test_priority.py``.
"""

from __future__ import annotations

import os
import sys
import threading

__all__ = ["thread_nice", "yield_priority"]


def thread_nice() -> int | None:
    """The calling thread's nice value (None where threads have none of their own)."""
    if not sys.platform.startswith("linux"):
        return None
    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


def yield_priority(nice: int) -> int | None:
    """Raise the calling thread's nice value to ``nice`` (0-19; never lowers it).

    Returns:
        The thread's nice value after the call; None off Linux (nothing set).
    """
    current = thread_nice()
    if current is None:
        return None
    if nice > current:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), nice)
    return thread_nice()
