"""The geometry thread's nice value (set per thread, never lowered, inherited, validated) and
thread counts (OpenCV's process-wide one restored after the run)."""

from __future__ import annotations

import sys
import threading

import cv2
import pytest

from edge.errors import ConfigError
from edge.pipeline import DemoSource, Pipeline, PipelineConfig, RunOptions, run
from edge.pipeline.priority import thread_nice, yield_priority

linux = pytest.mark.skipif(not sys.platform.startswith("linux") or thread_nice() > 14,
                           reason="per-thread nice values: Linux, with room to raise them")


def _in_thread(fn):
    out = {}

    def body():
        out["value"] = fn()
        child = {}
        t = threading.Thread(target=lambda: child.setdefault("nice", thread_nice()))
        t.start()
        t.join()
        out["child"] = child["nice"]

    t = threading.Thread(target=body)
    t.start()
    t.join()
    return out


@linux
def test_yield_priority_is_per_thread_inherited_and_never_lowered():
    before = thread_nice()
    got = _in_thread(lambda: (yield_priority(before + 5), yield_priority(before + 2)))
    assert got["value"] == (before + 5, before + 5)        # the second call does not lower it
    assert got["child"] == before + 5                      # a thread it starts inherits it
    assert thread_nice() == before                         # the caller's thread is untouched


@linux
def test_the_geometry_thread_takes_the_configured_nice_value():
    before = thread_nice()
    pipe = Pipeline(config=PipelineConfig(geometry_nice=before + 3), precompile=False)
    got = _in_thread(lambda: (pipe.configure_geometry_thread(), thread_nice()))
    assert got["value"][1] == before + 3 and thread_nice() == before
    with pytest.raises(ConfigError, match="geometry_nice=20 must be a nice value from 0"):
        PipelineConfig(geometry_nice=20)


def test_geometry_threads_set_opencv_for_the_run_and_restore_it():
    before = cv2.getNumThreads()
    want = 1 if before != 1 else 2
    seen = []
    pipe = Pipeline(config=PipelineConfig(geometry_threads=want))
    run(DemoSource(height=48, width=64, frames=3), pipe, RunOptions(progress=False),
        on_result=lambda *_: seen.append(cv2.getNumThreads()))
    assert seen == [want] * 3 and cv2.getNumThreads() == before
    # the default leaves OpenCV's pool alone (the pipeline's FPS measured the same)
    seen.clear()
    run(DemoSource(height=48, width=64, frames=2), Pipeline(), RunOptions(progress=False),
        on_result=lambda *_: seen.append(cv2.getNumThreads()))
    assert seen == [before] * 2
