"""The start-up checks of a run, all before any output file is created: :func:`preflight`.

In order: the source can feed the pipeline (:meth:`Pipeline.check_source`);
its first *readable* frame is read (unusable frames before it are skipped
and counted like any later one; only a source with no readable frame at all
is an InputError); that frame goes through both stages (the rig against
the source size, the model's inputs and output against what the runtime
feeds it: an ONNX Runtime error here is the model's fault, InputError); the
``--serve`` port is bound. The model's declared inputs, output name and fixed
sizes were checked against its metadata when it loaded
(:func:`edge.pipeline.model.check_runner`). The first frame and its result
are then the run's first (:class:`Ready`), so nothing is read or computed
twice (and a geometry-mode persistence filter counts the frame once).

A failed check raises before the output folder holds anything, so a failed
start leaves nothing behind.

Tested by ``tests/pipeline/test_preflight.py`` and ``tests/cli/test_run.py``.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

from edge.data.frame import Frame
from edge.errors import BackendError, InputError
from edge.pipeline.core import Pipeline, PipelineResult
from edge.pipeline.options import RunOptions
from edge.pipeline.sources import CorruptFrame, ReadFailure, Source

__all__ = ["Ready", "first_frame", "preflight"]

log = logging.getLogger("edge.pipeline")


@dataclasses.dataclass
class Ready:
    """What the start-up checks hand to the run.

    Attributes:
        frame: the source's first readable frame (the run's first frame).
        result: that frame's result (both stages ran on it), the run's first.
        skipped: unusable frames read before it (counted as corrupt).
        server: the started MJPEG server (``--serve``), or None.
    """

    frame: Frame | None = None
    result: PipelineResult | None = None
    skipped: int = 0
    server: Any = None

    def close(self) -> None:
        """Stop the server when the run does not start."""
        if self.server is not None:
            self.server.stop()
            self.server = None


def _no_frame(source: Source, skipped: int, last: str | None) -> InputError:
    detail = f"; {skipped} unusable, last: {last}" if skipped else ""
    return InputError(f"{source.description} has no readable frame{detail}; check the "
                      f"files or the device")


def first_frame(source: Source, pipeline: Pipeline, options: RunOptions, *,
                checkpoint: Any = None) -> tuple[Frame, PipelineResult, int]:
    """The source's first frame that both stages accept, its result, and the unusable ones
    skipped.

    Args:
        checkpoint: called between reads (a stop signal during start-up raises there).

    Raises:
        InputError: no readable frame, ``max_corrupt`` unusable ones in a row,
            a frame the model cannot take, a rig that disagrees with the source.
        BackendError: a live source gave no frame for ``reconnect_timeout`` s.
    """
    skipped, failures, last = 0, 0, None
    t0 = time.monotonic()
    while True:
        if checkpoint is not None:
            checkpoint()
        try:
            frame = source.read()
        except CorruptFrame as exc:
            frame, last = None, str(exc)
        except ReadFailure as exc:
            failures += 1
            if time.monotonic() - t0 > options.reconnect_timeout:
                raise BackendError(f"{source.description} gave no frame in "
                                   f"{options.reconnect_timeout:.0f} s ({exc}); check the "
                                   f"cable and the device") from None
            time.sleep(min(options.retry_backoff[1],
                           options.retry_backoff[0] * 2.0 ** (failures - 1)))
            continue
        else:
            if frame is None:
                raise _no_frame(source, skipped, last)
            try:
                prepared = pipeline.geometry_stage(frame)
            except InputError as exc:
                frame, last = None, f"frame {frame.name}: {exc}"
        if frame is None:
            skipped += 1
            if skipped <= 5:
                log.warning("skipped an unusable frame at start-up: %s", last)
            if skipped >= options.max_corrupt:
                raise InputError(f"{skipped} unusable frames in a row from "
                                 f"{source.description} and no readable one; last: {last}")
            continue
        return frame, _dry_run(pipeline, prepared, source), skipped


def _dry_run(pipeline: Pipeline, prepared: Any, source: Source) -> PipelineResult:
    """The inference stage on the first frame; ONNX Runtime errors become InputError."""
    try:
        return pipeline.inference_stage(prepared)
    except InputError:
        raise
    except Exception as exc:
        if not type(exc).__module__.startswith("onnxruntime"):
            raise
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InputError(f"model {pipeline.model_path} cannot run the first frame of "
                         f"{source.description}: {first[:300]}; re-export it with "
                         f"edge-export") from None


def preflight(source: Source, pipeline: Pipeline, options: RunOptions, *,
              checkpoint: Any = None) -> Ready:
    """Every start-up check of a run (see the module docstring); nothing is written.

    Args:
        source: the opened source.
        pipeline: the built pipeline.
        options: the run's options (``serve``, ``max_corrupt``, timeouts).
        checkpoint: called between steps (raises on a start-up stop signal).

    Returns:
        :class:`Ready`: the first frame and its result, the skipped count, the
        started server.

    Raises:
        InputError: see :func:`first_frame`; the ``--serve`` port is taken; the
            ``--record`` folder is unusable (:func:`edge.pipeline.recorder.check_record_dir`).
    """
    if options.record is not None:
        from edge.pipeline.recorder import check_record_dir

        check_record_dir(options.record)
    if not source.opened:
        source.open()
    pipeline.check_source(source.description, provides=source.provides,
                          calibrated=source.calibrated)
    frame, result, skipped = first_frame(source, pipeline, options, checkpoint=checkpoint)
    ready = Ready(frame=frame, result=result, skipped=skipped)
    if options.serve is not None:
        from edge.pipeline.mjpeg import MjpegServer

        ready.server = MjpegServer(options.serve).start()
    if checkpoint is not None:
        try:
            checkpoint()
        except BaseException:
            ready.close()
            raise
    return ready
