"""The stage threads of a run and the bounded queues between them.

::

    capture ──q0──▶ geometry ──q1──▶ inference ──q2──▶ output

:class:`RunState` holds one run's queues (``queue_size`` frames each), its
stop / abort flags, its counters and its first error. The capture stage
(:mod:`edge.pipeline.capture`) fills q0; :func:`stage_loop` is the geometry
and the inference stage alike (:func:`geometry_work`,
:func:`inference_work`); the output stage (:mod:`edge.pipeline.output_stage`)
empties q2 in the calling thread.

Back-pressure: with dropping on (``drop="oldest"``, or ``auto`` for a live
source) a full queue discards its oldest frame, counted under the name of
the stage that queue feeds (:data:`QUEUES`); otherwise the producer waits.
An abort (a second signal, an error) stops every wait: producers raise
:class:`Stop`, consumers see the end marker :data:`END`.

Tested by ``tests/pipeline/test_loop.py`` and ``tests/pipeline/test_faults.py``.
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from edge.data.frame import Frame
from edge.errors import InputError
from edge.pipeline.core import Pipeline
from edge.pipeline.options import RunOptions
from edge.pipeline.result import PipelineResult, Prepared
from edge.pipeline.sources import Source
from edge.pipeline.summary import RunSummary

__all__ = ["END", "OUTPUT", "QUEUES", "FrameItem", "RunState", "Stop", "geometry_work",
           "inference_work", "stage_loop"]

log = logging.getLogger("edge.pipeline")

#: The stage each queue feeds (the key of its drop count), by queue index.
QUEUES = ("geometry", "inference", "output")
#: Index of the queue the output stage empties.
OUTPUT = 2
#: End-of-stream marker passed down the queues.
END: Any = object()


@dataclasses.dataclass
class FrameItem:
    """One frame on its way through the stages.

    Attributes:
        seq: capture sequence number.
        frame: the source frame.
        t_start: capture start, ``time.perf_counter()`` seconds.
        timings: per stage latencies so far, milliseconds.
        camera_reasons: camera faults since the previous frame (degraded reasons).
        prepared: the geometry stage's output, until the inference stage takes it.
        result: the inference stage's output (set at capture for the frame the
            start-up checks ran through both stages).
        counts: the run's fault counters as this frame saw them (``read_failures``,
            ``reconnects``, ``corrupt_frames``: before it was captured, and
            unusable frames before it in the geometry stage), for its stats line.
    """

    seq: int
    frame: Frame
    t_start: float
    timings: dict[str, float]
    camera_reasons: list[str]
    prepared: Prepared | None = None
    result: PipelineResult | None = None
    counts: dict[str, int] = dataclasses.field(default_factory=dict)


class Stop(Exception):
    """Internal: a stage stops because the run is aborting."""


class RunState:
    """One run's shared state: queues, flags, counters and the first error.

    Attributes:
        stop: set to stop capturing; the frames in flight are finished.
        abort: set to drop the frames in flight too.
        summary: the :class:`RunSummary` the stages count into (under ``lock``).
        error: the first exception of any stage, re-raised by the run.
        stopped_by: the first stop reason (``SIGINT``, ``frames`` ...).
        stop_at: when the stop was requested, ``time.monotonic()`` seconds.
        capture_thread: the capture stage's thread (see :meth:`get`).
        last_good: when the source last delivered a frame, monotonic seconds.
        consecutive_bad: unusable frames in a row (capture and geometry).
        bad_by_stage: unusable frames per stage (``capture``, ``geometry``).
        first: a frame read ahead by the start-up checks, captured first.
        first_result: its result (the start-up checks ran both stages on it).
    """

    def __init__(self, source: Source, pipeline: Pipeline, options: RunOptions, *,
                 first: Frame | None = None, first_result: PipelineResult | None = None,
                 skipped: int = 0) -> None:
        self.source, self.pipeline, self.options = source, pipeline, options
        self.dropping = options.drop == "oldest" or (options.drop == "auto" and source.live)
        self.queues: list[queue.Queue[Any]] = [queue.Queue(maxsize=options.queue_size)
                                               for _ in QUEUES]
        self.stop = threading.Event()
        self.abort = threading.Event()
        self.lock = threading.Lock()
        self.summary = RunSummary(mode=pipeline.mode, source=source.description,
                                  precompile_s=pipeline.precompile_s)
        self.error: BaseException | None = None
        self.stopped_by: str | None = None
        self.stop_at: float | None = None
        self.capture_thread: threading.Thread | None = None
        self.last_good = time.monotonic()
        self.consecutive_bad = 0
        self.first, self.first_result = first, first_result
        self.bad_by_stage = {"capture": int(skipped), "geometry": 0}
        self.summary.corrupt_frames = int(skipped)

    # ------------------------------------------------------------------ queues
    def put(self, index: int, item: Any) -> None:
        """Queue ``item`` into queue ``index``, dropping the oldest or waiting when full.

        Raises:
            Stop: the run is aborting while a frame waits for room.
        """
        q = self.queues[index]
        if item is not END and self.dropping:
            while True:
                try:
                    q.put_nowait(item)
                    return
                except queue.Full:
                    try:
                        q.get_nowait()
                        with self.lock:
                            self.summary.dropped[QUEUES[index]] += 1
                    except queue.Empty:
                        pass
        while True:
            try:
                q.put(item, timeout=0.1)
                return
            except queue.Full:
                if not self.abort.is_set():
                    continue
                if item is not END:
                    raise Stop from None
                try:                            # aborting: make room for the end marker
                    q.get_nowait()
                except queue.Empty:
                    pass

    def get(self, index: int) -> Any:
        """The next item of queue ``index``, or :data:`END`.

        While aborting, the stages after an error and those before the output
        get :data:`END` at once (their producer may never send it). The
        output stage waits for the capture at most ``stop_grace`` seconds
        after a stop: a capture stuck inside the driver aborts the run.
        """
        q = self.queues[index]
        while True:
            try:
                return q.get(timeout=0.1)
            except queue.Empty:
                if self.abort.is_set() and (self.error is not None or index < OUTPUT):
                    return END
                capture = self.capture_thread
                if (index == OUTPUT and self.stop_at is not None and capture is not None
                        and capture.is_alive()
                        and time.monotonic() - self.stop_at > self.options.stop_grace):
                    log.warning("%s did not return within %.0f s of the stop; closing the "
                                "outputs without it", self.source.description,
                                self.options.stop_grace)
                    self.abort.set()
                    return END

    # ------------------------------------------------------------------ stopping
    def request_stop(self, reason: str | None = None) -> None:
        """Stop capturing (first reason wins); the frames in flight are finished."""
        with self.lock:
            if reason is not None and self.stopped_by is None:
                self.stopped_by = reason
            if self.stop_at is None:
                self.stop_at = time.monotonic()
        self.stop.set()

    def fail(self, exc: BaseException) -> None:
        """Record the run's first error and abort."""
        with self.lock:
            if self.error is None:
                self.error = exc
        self.request_stop()
        self.abort.set()

    # ------------------------------------------------------------------ faults
    def backoff(self, attempt: int) -> float:
        """Seconds before retry ``attempt`` (1, 2 ...): doubling from the first delay."""
        lo, hi = self.options.retry_backoff
        return min(hi, lo * 2.0 ** max(0, attempt - 1))

    def capture_counts(self) -> dict[str, int]:
        """The capture-side fault counters now (a frame's snapshot when it is captured)."""
        with self.lock:
            s = self.summary
            return {"read_failures": s.read_failures, "reconnects": s.reconnects,
                    "corrupt_capture": self.bad_by_stage["capture"]}

    def note_bad(self, what: str, exc: Exception, stage: str = "capture") -> None:
        """Count and log an unusable frame (``stage``: ``capture`` or ``geometry``).

        Raises:
            InputError: ``max_corrupt`` unusable frames in a row.
        """
        with self.lock:
            self.bad_by_stage[stage] += 1
            self.summary.corrupt_frames += 1
            n = self.summary.corrupt_frames
        self.consecutive_bad += 1
        if n <= 5 or n % 100 == 0:
            log.warning("skipped %s (%d so far): %s", what, n, exc)
        if self.consecutive_bad >= self.options.max_corrupt:
            raise InputError(f"{self.consecutive_bad} unusable frames in a row from "
                             f"{self.source.description}; last: {exc}")


def geometry_work(pipeline: Pipeline, item: FrameItem) -> None:
    """The geometry stage's work on one frame (:meth:`Pipeline.geometry_stage`); none for
    a frame the start-up checks already ran."""
    if item.result is None:
        item.prepared = pipeline.geometry_stage(item.frame)
        item.timings.update(item.prepared.timings_ms)


def inference_work(pipeline: Pipeline, item: FrameItem) -> None:
    """The inference stage's work on one frame (:meth:`Pipeline.inference_stage`)."""
    if item.result is None:
        assert item.prepared is not None, "the geometry stage runs first"
        item.result = pipeline.inference_stage(item.prepared,
                                               camera_reasons=item.camera_reasons)
    item.timings.update(item.result.timings_ms)
    item.prepared = None


def stage_loop(state: RunState, index: int,
               work: Callable[[Pipeline, FrameItem], None], *, skip_bad: bool = False,
               setup: Callable[[], Any] | None = None) -> None:
    """A processing stage: items of queue ``index`` through ``work`` into queue ``index + 1``.

    Runs until :data:`END` (then passes it on) or an abort; any error is
    handed to the run (:meth:`RunState.fail`).

    Args:
        state: the run.
        index: the queue the stage empties.
        work: ``work(pipeline, item)`` fills in the item.
        skip_bad: an InputError skips the frame as unusable
            (:meth:`RunState.note_bad`) instead of ending the run.
        setup: called once in the stage's thread first.
    """
    try:
        if setup is not None:
            setup()
        while (item := state.get(index)) is not END:
            if state.abort.is_set():
                continue
            try:
                work(state.pipeline, item)
            except InputError as exc:
                if not skip_bad:
                    raise
                state.note_bad(f"frame {item.frame.name}", exc, "geometry")
                continue
            if skip_bad:
                state.consecutive_bad = 0
                with state.lock:
                    item.counts["corrupt_geometry"] = state.bad_by_stage["geometry"]
            state.put(index + 1, item)
    except Stop:
        pass
    except Exception as exc:  # noqa: BLE001 - handed to the main thread
        state.fail(exc)
    finally:
        state.put(index + 1, END)
