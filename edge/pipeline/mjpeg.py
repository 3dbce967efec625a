"""An MJPEG stream of the overlay over HTTP, for headless boards (``edge-run --serve PORT``).

``http.server`` in a daemon thread, bound to 127.0.0.1 by default (reach it
from another machine through an SSH tunnel: ``ssh -L 8080:localhost:8080
robot``). Endpoints:

- ``/`` or ``/stream.mjpg``: ``multipart/x-mixed-replace; boundary=frame``,
  one ``image/jpeg`` part (with ``Content-Length``) per new frame; browsers
  and ``ffplay``/VLC play it;
- ``/snapshot.jpg``: the latest frame as one JPEG.

Frames are JPEG-encoded lazily, once per published frame, by the first
client that asks for it, so an unwatched stream costs nothing.
"""

from __future__ import annotations

import http.server
import socketserver
import threading
from typing import Any

import cv2
import numpy as np

from edge.errors import InputError

__all__ = ["BOUNDARY", "MjpegServer"]

BOUNDARY = "frame"


class _Handler(http.server.BaseHTTPRequestHandler):
    server: _HttpServer  # type: ignore[assignment]
    protocol_version = "HTTP/1.0"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - stdlib name
        return None

    def do_GET(self) -> None:  # noqa: N802 - stdlib name
        owner = self.server.owner
        path = self.path.split("?", 1)[0]
        if path in ("/", "/stream.mjpg"):
            self._stream(owner)
        elif path == "/snapshot.jpg":
            jpeg, _ = owner.wait_jpeg(-1, timeout=5.0)
            if jpeg is None:
                self.send_error(503, "no frame yet")
                return
            self.send_response(200)
            self.send_header("Content-Type", "image/jpeg")
            self.send_header("Content-Length", str(len(jpeg)))
            self.end_headers()
            self.wfile.write(jpeg)
        else:
            self.send_error(404, "use / (MJPEG stream) or /snapshot.jpg")

    def _stream(self, owner: MjpegServer) -> None:
        self.send_response(200)
        self.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={BOUNDARY}")
        self.send_header("Cache-Control", "no-cache, private")
        self.send_header("Pragma", "no-cache")
        self.end_headers()
        last = -1
        with owner.client():
            while not owner.closing:
                jpeg, seq = owner.wait_jpeg(last, timeout=0.5)
                if jpeg is None:
                    continue
                try:
                    self.wfile.write(f"--{BOUNDARY}\r\nContent-Type: image/jpeg\r\n"
                                     f"Content-Length: {len(jpeg)}\r\n\r\n".encode("ascii"))
                    self.wfile.write(jpeg)
                    self.wfile.write(b"\r\n")
                    self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError, OSError):
                    return
                last = seq


class _HttpServer(socketserver.ThreadingMixIn, http.server.HTTPServer):
    daemon_threads = True
    allow_reuse_address = True
    owner: MjpegServer


class _ClientCount:
    def __init__(self, owner: MjpegServer) -> None:
        self.owner = owner

    def __enter__(self) -> None:
        with self.owner._cond:
            self.owner.clients += 1

    def __exit__(self, *exc: object) -> None:
        with self.owner._cond:
            self.owner.clients -= 1


class MjpegServer:
    """Serve the latest published frame as an MJPEG stream.

    Args:
        port: TCP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
        host: address to bind (default loopback only).
        quality: JPEG quality, 1..100.
    """

    def __init__(self, port: int, *, host: str = "127.0.0.1", quality: int = 80) -> None:
        if not 0 <= int(port) <= 65535:
            raise InputError(f"--serve {port}: a TCP port is 0..65535 (0 picks a free one)")
        self.host, self.requested_port, self.quality = host, int(port), int(quality)
        self._cond = threading.Condition()
        self._frame: np.ndarray | None = None
        self._seq = -1
        self._jpeg: bytes | None = None
        self._jpeg_seq = -1
        self.clients = 0
        self.closing = False
        self._httpd: _HttpServer | None = None
        self._thread: threading.Thread | None = None

    def start(self) -> MjpegServer:
        """Bind and serve in a daemon thread.

        Raises:
            InputError: the port is taken or cannot be bound.
        """
        try:
            httpd = _HttpServer((self.host, self.requested_port), _Handler)
        except OSError as exc:
            raise InputError(f"--serve {self.requested_port}: cannot listen on {self.host} "
                             f"({exc.strerror}); pick another port, or 0 for a free one"
                             ) from None
        httpd.owner = self
        self._httpd = httpd
        self._thread = threading.Thread(target=httpd.serve_forever, kwargs={"poll_interval": 0.2},
                                        name="edge-mjpeg", daemon=True)
        self._thread.start()
        return self

    @property
    def port(self) -> int:
        """The bound port (the requested one, or the free one picked for 0)."""
        return int(self._httpd.server_address[1]) if self._httpd else self.requested_port

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def client(self) -> _ClientCount:
        return _ClientCount(self)

    def publish(self, rgb: np.ndarray) -> None:
        """Make ``rgb`` ((H, W, 3) uint8 RGB) the latest frame; the caller must not modify it."""
        with self._cond:
            self._frame = rgb
            self._seq += 1
            self._cond.notify_all()

    def wait_jpeg(self, after: int, timeout: float) -> tuple[bytes | None, int]:
        """The JPEG of the first frame newer than sequence number ``after`` (or None on timeout)."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._seq > after or self.closing, timeout):
                return None, after
            if self._frame is None or self.closing:
                return None, after
            if self._jpeg_seq != self._seq:
                ok, buf = cv2.imencode(".jpg", cv2.cvtColor(self._frame, cv2.COLOR_RGB2BGR),
                                       [cv2.IMWRITE_JPEG_QUALITY, self.quality])
                self._jpeg = buf.tobytes() if ok else None
                self._jpeg_seq = self._seq
            return self._jpeg, self._seq

    def stop(self) -> None:
        """Stop serving; open streams end within half a second."""
        with self._cond:
            self.closing = True
            self._cond.notify_all()
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._httpd = None
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
