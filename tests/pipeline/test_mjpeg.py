"""The MJPEG endpoint: a real HTTP client on 127.0.0.1 reads the multipart stream."""

from __future__ import annotations

import socket
import threading
import time
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from edge.errors import InputError
from edge.pipeline import DemoSource, Pipeline, RunOptions, run
from edge.pipeline.mjpeg import MjpegServer


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _open(url: str, deadline: float):
    while True:
        try:
            return urllib.request.urlopen(url, timeout=10)
        except (urllib.error.URLError, ConnectionError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def _read_parts(response, n: int) -> list[bytes]:
    """Read ``n`` JPEG parts of a multipart/x-mixed-replace stream (Content-Length framed)."""
    boundary = response.headers.get_param("boundary").encode()
    parts = []
    while len(parts) < n:
        line = response.readline()
        if not line:
            break
        if line.strip() != b"--" + boundary:
            continue
        headers = {}
        while (h := response.readline().strip()):
            key, _, value = h.decode().partition(":")
            headers[key.strip().lower()] = value.strip()
        assert headers["content-type"] == "image/jpeg"
        parts.append(response.read(int(headers["content-length"])))
    return parts


def test_the_overlay_is_streamed_to_an_http_client():
    port = _free_port()
    stop = threading.Event()
    out = {}

    def target():
        out["summary"] = run(DemoSource(height=48, width=64), Pipeline(),
                             RunOptions(serve=port, progress=False), stop_event=stop)

    worker = threading.Thread(target=target)
    worker.start()
    try:
        resp = _open(f"http://127.0.0.1:{port}/", time.monotonic() + 60)
        assert resp.headers.get_content_type() == "multipart/x-mixed-replace"
        parts = _read_parts(resp, 3)
        resp.close()
        snap = _open(f"http://127.0.0.1:{port}/snapshot.jpg", time.monotonic() + 10).read()
        with pytest.raises(urllib.error.HTTPError, match="404"):
            urllib.request.urlopen(f"http://127.0.0.1:{port}/other", timeout=10)
    finally:
        stop.set()
        worker.join(timeout=60)
    assert len(parts) == 3
    for jpeg in parts + [snap]:
        img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape == (48, 64, 3)
    assert out["summary"].stopped_by == "stop"
    assert out["summary"].outputs["stream"] == f"http://127.0.0.1:{port}/"


def test_a_taken_port_is_an_input_error():
    first = MjpegServer(0).start()
    try:
        with pytest.raises(InputError, match=f"--serve {first.port}: cannot listen"):
            MjpegServer(first.port).start()
    finally:
        first.stop()
