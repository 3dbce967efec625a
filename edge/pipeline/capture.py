"""The capture stage of a run: read the source, survive its faults, queue the frames.

Fault rules (the run never crashes on a flaky camera):

- :class:`ReadFailure`: counted and retried with exponential back-off
  (``retry_backoff``); after ``reopen_after`` failures in a row the source
  is reopened; the next frame is flagged ``"camera read failures"``;
- :class:`Disconnected`: counted, the source is reopened with back-off
  until it returns; the next frame is flagged ``"camera reconnected"``;
- :class:`CorruptFrame`: skipped and logged (``max_corrupt`` in a row end
  the run with an InputError);
- no frame for ``reconnect_timeout`` seconds: the source is lost for good
  (BackendError, exit 1).

Tested by ``tests/pipeline/test_faults.py``.
"""

from __future__ import annotations

import logging
import time

from edge.errors import BackendError, InputError
from edge.pipeline.sources import CorruptFrame, Disconnected, ReadFailure
from edge.pipeline.stages import END, FrameItem, RunState, Stop

__all__ = ["capture_loop", "reopen_source"]

log = logging.getLogger("edge.pipeline")


def reopen_source(state: RunState, reason: str) -> bool:
    """Reopen the source with back-off until it opens; False when the run stops first.

    Raises:
        BackendError: no frame for ``reconnect_timeout`` seconds.
    """
    attempt = 0
    while not state.stop.is_set():
        waited = time.monotonic() - state.last_good
        if waited > state.options.reconnect_timeout:
            raise BackendError(f"{state.source.description} lost: no frame for "
                               f"{waited:.0f} s after {attempt} reopen attempt(s) "
                               f"({reason}); check the cable and the device")
        attempt += 1
        with state.lock:
            state.summary.reopen_attempts += 1
        try:
            state.source.reopen()
        except (InputError, ReadFailure, OSError) as exc:
            log.warning("reopening %s failed (attempt %d): %s", state.source.description,
                        attempt, exc)
            state.stop.wait(state.backoff(attempt))
            continue
        with state.lock:
            state.summary.reconnects += 1
        log.warning("reopened %s after %s", state.source.description, reason)
        return True
    return False


class _Capture:
    """The capture loop's own state: sequence number, failures in a row, pending reasons."""

    def __init__(self, state: RunState) -> None:
        self.state = state
        self.seq = 0
        self.failures = 0
        self.reasons: list[str] = []

    def run(self) -> None:
        state, frames = self.state, self.state.options.frames
        try:
            while not state.stop.is_set():
                if frames is not None and self.seq >= frames:
                    state.request_stop("frames")
                    break
                if not self.step():
                    break
        except Stop:
            pass
        except Exception as exc:  # noqa: BLE001 - handed to the main thread
            state.fail(exc)
        finally:
            state.put(0, END)

    def step(self) -> bool:
        """Read (or try to) one frame; False when the capture ends."""
        state = self.state
        t0 = time.perf_counter()
        counts = state.capture_counts()
        try:
            if state.first is not None:        # read and run by the start-up checks
                frame, result = state.first, state.first_result
                state.first = state.first_result = None
            else:
                frame, result = state.source.read(), None
        except Disconnected as exc:
            return self._disconnected(exc)
        except ReadFailure as exc:
            return self._failed(exc)
        except CorruptFrame as exc:
            state.note_bad("a corrupt frame", exc)
            return True
        if frame is None:
            return False
        self.failures = 0
        state.consecutive_bad = 0
        state.last_good = time.monotonic()
        timings = {"capture": (time.perf_counter() - t0) * 1e3}
        with state.lock:
            state.summary.frames_read += 1
        state.put(0, FrameItem(self.seq, frame, t0, timings, self.reasons, counts=counts,
                               result=result))
        self.reasons = []
        self.seq += 1
        return True

    def _disconnected(self, exc: Disconnected) -> bool:
        state = self.state
        with state.lock:
            state.summary.disconnects += 1
        log.warning("%s disconnected: %s", state.source.description, exc)
        self.reasons.append("camera reconnected")
        if not reopen_source(state, f"a disconnect: {exc}"):
            return False
        self.failures = 0
        return True

    def _failed(self, exc: ReadFailure) -> bool:
        state, opts = self.state, self.state.options
        self.failures += 1
        with state.lock:
            state.summary.read_failures += 1
            n = state.summary.read_failures
        if n <= 5 or n % 100 == 0:
            log.warning("read failure %d of %s: %s", n, state.source.description, exc)
        if "camera read failures" not in self.reasons:
            self.reasons.append("camera read failures")
        waited = time.monotonic() - state.last_good
        if waited > opts.reconnect_timeout:
            raise BackendError(f"{state.source.description} lost: no frame for "
                               f"{waited:.0f} s ({exc}); check the cable and "
                               f"the device") from None
        if self.failures % opts.reopen_after == 0:
            return reopen_source(state, f"{self.failures} read failures in a row")
        state.stop.wait(state.backoff(self.failures))
        return True


def capture_loop(state: RunState) -> None:
    """The capture stage (a thread's target): frames of the source into queue 0, then END."""
    _Capture(state).run()
