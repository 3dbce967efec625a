"""The threaded run loop behind ``edge-run``: capture, geometry and inference overlap.

Four stages, each in its own thread, joined by bounded queues
(``queue_size`` frames each; :mod:`edge.pipeline.stages`)::

    capture ──q0──▶ geometry (disparity, DT, modality) ──q1──▶ inference + post ──q2──▶ output

The output stage (overlay, video, masks, stats, MJPEG, window;
:mod:`edge.pipeline.output_stage`) runs in the calling thread, which also
receives SIGINT/SIGTERM. ONNX Runtime and OpenCV release the GIL while
they compute, so throughput approaches that of the slowest stage rather
than the sum of all.

Back-pressure: with ``drop="none"`` a full queue blocks the stage before it
(nothing is lost; the default for files, datasets and the demo); with
``drop="oldest"`` (the default for live cameras) the oldest queued frame is
discarded instead, so the output shows the newest frame and latency stays
bounded. Drops are counted per queue.

Faults never crash the loop (:mod:`edge.pipeline.capture`): read failures
are retried with exponential back-off (``retry_backoff``), the source is
reopened after ``reopen_after`` failures in a row or on a disconnect,
corrupt frames are skipped and logged; only a source that yields nothing
for ``reconnect_timeout`` seconds ends the run (:class:`BackendError`,
exit 1). Before any output is written the run claims its folder
(:mod:`edge.pipeline.outdir`: one run per folder) and passes its start-up
checks (:mod:`edge.pipeline.preflight`: the first readable frame through
both stages, the ``--serve`` port). A full or failing disk stops the
recording, not the run (:mod:`edge.pipeline.guard`). SIGINT/SIGTERM stop
the capture; the frames in flight are finished and every output is flushed
and closed; a second signal drops the frames in flight, and the stop
sequence still closes the outputs and writes the summary (the handlers stay
installed until the run returns: :mod:`edge.pipeline.signals`). The
summary (per-stage p50/p90/p99 latency, FPS, drops, faults, the recording's
state; :mod:`edge.pipeline.summary`) is returned, written to
``summary.json`` (on stderr when the disk cannot take it) and printed by
the CLI.

Tested by ``tests/pipeline/test_loop.py``, ``tests/pipeline/test_faults.py``
and ``tests/cli/test_run.py``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import logging
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2

from edge.io import json_default, write_json_atomic, write_text_atomic
from edge.pipeline.capture import capture_loop
from edge.pipeline.core import Pipeline, PipelineResult
from edge.pipeline.guard import DISK_ERRNOS
from edge.pipeline.options import DROP_POLICIES, RunOptions
from edge.pipeline.outdir import OutDir
from edge.pipeline.output_stage import OutputStage
from edge.pipeline.preflight import Ready, preflight
from edge.pipeline.signals import StopSignals
from edge.pipeline.sources import Source
from edge.pipeline.stages import (
    END,
    OUTPUT,
    RunState,
    geometry_work,
    inference_work,
    stage_loop,
)
from edge.pipeline.summary import STAGES, RunSummary, finite

__all__ = ["DROP_POLICIES", "STAGES", "RunOptions", "RunSummary", "run"]

log = logging.getLogger("edge.pipeline")


def run(source: Source, pipeline: Pipeline, options: RunOptions | None = None, *,
        stop_event: threading.Event | None = None, handle_signals: bool = False,
        on_result: Callable[[PipelineResult, Any], bool | None] | None = None,
        config: dict[str, Any] | None = None, signals: StopSignals | None = None,
        ready: Ready | None = None, claim: OutDir | None = None) -> RunSummary:
    """Run a source through a pipeline until it ends, ``--frames`` are done or a stop.

    Args:
        source: an opened or unopened :class:`Source` (opened here if needed,
            closed at the end).
        pipeline: the :class:`Pipeline`.
        options: :class:`RunOptions`.
        stop_event: set it (from any thread) to stop the run cleanly.
        handle_signals: install SIGINT/SIGTERM handlers for a clean shutdown
            (main thread only; restored when the run returns), unless
            ``signals`` is given.
        on_result: called in the output thread with (result, frame) per
            frame; returning False stops the run.
        config: the resolved run config to save as ``run.yaml`` (the
            pipeline's and source's settings are added).
        signals: the caller's installed :class:`StopSignals` (edge-run's,
            from its start-up on).
        ready: the start-up checks' result (:func:`preflight`); None: they run here.
        claim: the output folder's claim (:class:`OutDir`); None: ``out_dir``
            is claimed here.

    Returns:
        :class:`RunSummary` (also written to ``summary.json`` under ``out_dir``).

    Raises:
        InputError: the source cannot be opened or cannot feed the pipeline,
            ``out_dir`` is held by another run or holds an earlier one.
        BackendError: the source was lost for good (no frame for
            ``reconnect_timeout``).
    """
    opts = options or RunOptions()
    with contextlib.ExitStack() as stack:
        # the geometry thread may set OpenCV's process-wide thread count
        stack.callback(cv2.setNumThreads, cv2.getNumThreads())
        if signals is None and handle_signals:
            signals = stack.enter_context(StopSignals())
        if claim is None and opts.out_dir is not None:
            claim = stack.enter_context(OutDir(opts.out_dir, overwrite=opts.overwrite,
                                               min_free_mb=opts.min_free_mb))
        if ready is None:
            try:
                ready = preflight(source, pipeline, opts,
                                  checkpoint=signals.checkpoint if signals else None)
            except BaseException:
                source.close()
                raise
        return _run_ready(source, pipeline, opts, ready, claim, signals=signals,
                          stop_event=stop_event, on_result=on_result, config=config)


def _run_ready(source: Source, pipeline: Pipeline, opts: RunOptions, ready: Ready,
               claim: OutDir | None, *, signals: StopSignals | None,
               stop_event: threading.Event | None, on_result: Any,
               config: dict[str, Any] | None) -> RunSummary:
    """The run after its start-up checks: outputs, stage threads, the stop sequence."""
    state = RunState(source, pipeline, opts, first=ready.frame, first_result=ready.result,
                     skipped=ready.skipped)
    out_dir = claim.path if claim is not None else None
    resolved = {"source": source.describe(), "pipeline": pipeline.describe(),
                "options": {k: (str(v) if isinstance(v, Path) else v)
                            for k, v in dataclasses.asdict(opts).items()},
                **(config or {})}
    output = OutputStage(source, opts, state.summary, on_result=on_result)
    threads: list[threading.Thread] = []
    try:
        if signals is not None:
            signals.attach(state)
        if claim is not None:
            removed = claim.clear_earlier() if claim.overwrite else []
            if removed:
                log.info("--overwrite: removed the earlier run's %s", ", ".join(removed))
            claim.started()
            _write_config(out_dir / "run.yaml", resolved)
        output.open(out_dir, server=ready.server)
        ready.server = None
        threads = _start_stages(state)
        while True:
            if stop_event is not None and stop_event.is_set() and not state.stop.is_set():
                state.request_stop("stop")
            item = state.get(OUTPUT)
            if item is END:
                break
            if state.abort.is_set():
                continue
            reason = output.handle(item)
            if reason is not None:
                state.request_stop(reason)
    except BaseException as exc:
        state.fail(exc)
        raise
    finally:
        ready.close()
        state.request_stop()
        for t in threads:
            t.join(timeout=opts.stop_grace if t is state.capture_thread else 60.0)
        output.close()
        if not threads or not threads[0].is_alive():
            source.close()              # else the capture thread is stuck inside the driver
        _finish_summary(state, output, pipeline, resolved, out_dir, signals)
    if state.error is not None:
        raise state.error
    return state.summary


def _start_stages(state: RunState) -> list[threading.Thread]:
    """Start the capture, geometry and inference threads (in that order)."""
    pipeline = state.pipeline
    targets: list[tuple[str, Callable[[], None]]] = [
        ("capture", functools.partial(capture_loop, state)),
        ("geometry", functools.partial(stage_loop, state, 0, geometry_work, skip_bad=True,
                                       setup=pipeline.configure_geometry_thread)),
        ("inference", functools.partial(stage_loop, state, 1, inference_work)),
    ]
    threads = []
    for name, target in targets:
        t = threading.Thread(target=target, name=f"edge-{name}", daemon=True)
        if name == "capture":
            state.capture_thread = t
        t.start()
        threads.append(t)
    return threads


def _finish_summary(state: RunState, output: OutputStage, pipeline: Pipeline,
                    resolved: dict[str, Any], out_dir: Path | None,
                    signals: StopSignals | None) -> None:
    """Complete the summary; write ``run.yaml`` again and ``summary.json`` under ``out_dir``.

    A disk that cannot take ``summary.json`` gets a warning and the summary
    on stderr instead (one JSON line).
    """
    summary = state.summary
    output.finish()
    summary.stopped_by = "error" if state.error is not None else (state.stopped_by or "end")
    summary.signals = list(signals.received) if signals is not None else []
    source = state.source
    consumed = summary.frames_read + state.bad_by_stage["capture"]
    if summary.stopped_by == "end" and source.length and consumed < source.length:
        text = (f"{source.description} ended after {consumed} of its {source.length} "
                f"frames (a truncated or damaged file?)")
        log.warning("%s", text)
        summary.warnings.append(text)
    if out_dir is None:
        return
    # again, now with what the first frame resolved (the stereo matcher's settings)
    resolved["pipeline"] = pipeline.describe()
    _write_config(out_dir / "run.yaml", resolved)
    try:
        write_json_atomic(out_dir / "summary.json", summary.to_dict())
    except OSError as exc:
        if exc.errno not in DISK_ERRNOS:
            raise
        log.warning("cannot write %s (%s); the summary follows on stderr",
                    out_dir / "summary.json", exc.strerror)
        print(json.dumps(summary.to_dict(), default=json_default), file=sys.stderr)


def _write_config(path: Path, resolved: dict[str, Any]) -> None:
    """``run.yaml``; a full or failing disk is a warning (the run goes on)."""
    import yaml

    try:
        write_text_atomic(path, "# edge-run: the resolved run config\n" + yaml.safe_dump(
            finite(resolved), sort_keys=False, default_flow_style=None))
    except OSError as exc:
        if exc.errno not in DISK_ERRNOS:
            raise
        log.warning("cannot write %s (%s)", path, exc.strerror)
