"""Watching a run in a browser: an HTTP server of motion JPEG.

A robot has no display; whoever drives it has a laptop on the same network.
:class:`MjpegServer` serves the frames published to it as a motion-JPEG
stream (``multipart/x-mixed-replace``, which every browser shows as a live
image and OpenCV, VLC and ffmpeg read as a video), with no dependency beyond
the standard library and OpenCV's JPEG encoder:

* ``/`` a page showing the stream;
* ``/stream.mjpg`` the stream: each client gets the newest frame as soon as
  it is published (a slow client skips frames; it never holds up the
  publisher, nor makes the server queue frames for it);
* ``/frame.jpg`` the newest frame alone (``curl -o now.jpg``).

A viewer that takes nothing for ``WRITE_TIMEOUT_S`` (a frozen tab, a
laptop gone from the network) is dropped; one that goes away is no error
of the run (nothing is printed). ``HEAD`` gets the headers a ``GET`` would.

``travrs segment --serve [HOST:]PORT`` publishes each frame's overlay.
Frames are encoded only while a client is connected, once per frame
whatever the number of clients.
"""

from __future__ import annotations

import html
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Optional, Set, Tuple

import numpy as np

from . import _args

__all__ = ["MjpegServer"]

_BOUNDARY = b"travrs-frame"

#: Seconds a viewer may take nothing (a write to it waits) before it is dropped.
WRITE_TIMEOUT_S = 30.0


class MjpegServer:
    """Serves the frames :meth:`publish` is given as a motion-JPEG stream
    on ``http://HOST:PORT/`` (see the module documentation), from threads
    of its own, until :meth:`close`.

    Args:
        host: the address to listen on: ``"127.0.0.1"`` (the default: this
            machine only) or ``"0.0.0.0"`` (every network the robot is on).
        port: the TCP port; 0 picks a free one (see :attr:`port`).
        quality: JPEG quality, 1–100.
        title: the page's title.

    Raises:
        OSError: the address cannot be listened on (the port is taken, the
            host is not this machine's).
        ValueError: ``port`` or ``quality`` out of range. TypeError: not an integer.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, quality: int = 80, title: str = "travrs") -> None:
        port = _args.integer("port", port, 0, 65535)
        self.quality = _args.integer("quality", quality, 1, 100)
        self.title = title
        self._cond = threading.Condition()
        self._jpeg: Optional[bytes] = None
        self._serial = 0  # frames encoded so far
        self._pending: Optional[np.ndarray] = None  # published while nobody watched
        self._clients = 0
        self._closing = False
        self.published = 0

        self._connections: Set[socket.socket] = set()  # the viewers' connections, shut by close()
        server = self

        class Handler(BaseHTTPRequestHandler):
            # A viewer that takes nothing for this long (a frozen tab, a
            # laptop gone from the network) is dropped: its thread would
            # otherwise wait in a write for ever.
            timeout = WRITE_TIMEOUT_S

            def setup(self) -> None:
                super().setup()
                with server._cond:
                    server._connections.add(self.connection)
                    closing = server._closing
                if closing:  # accepted while closing: close() may have shut the others already
                    self.close_connection = True
                    self.connection.shutdown(socket.SHUT_RDWR)

            def handle(self) -> None:
                try:
                    super().handle()
                except OSError:  # the viewer went away, stopped reading, or close() shut it: not an error of the run
                    self.close_connection = True

            def finish(self) -> None:
                with server._cond:
                    server._connections.discard(self.connection)
                try:
                    super().finish()
                except OSError:
                    pass

            def do_GET(self, head: bool = False) -> None:
                path = self.path.split("?", 1)[0]
                if path in ("/", "/index.html"):
                    self._send(200, "text/html; charset=utf-8", server._page(), head)
                elif path == "/frame.jpg":
                    jpeg = server._newest()
                    if jpeg is None:
                        self._send(503, "text/plain; charset=utf-8", b"no frame yet\n", head)
                    else:
                        self._send(200, "image/jpeg", jpeg, head)
                elif path == "/stream.mjpg":
                    server._stream(self, head)
                else:
                    self._send(404, "text/plain; charset=utf-8", b"not found: try /, /stream.mjpg or /frame.jpg\n",
                               head)

            def do_HEAD(self) -> None:  # curl -I, link checkers: the headers a GET would get
                self.do_GET(head=True)

            def _send(self, code: int, kind: str, body: bytes, head: bool = False) -> None:
                self.send_response(code)
                self.send_header("Content-Type", kind)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                if not head:
                    self.wfile.write(body)

            def log_message(self, *args: Any) -> None:  # no line per request on stderr
                pass

        self._server = ThreadingHTTPServer((host, port), Handler)
        self._server.daemon_threads = True
        addr = self._server.server_address
        #: The address listened on, and the port (the one picked for port 0).
        self.host: str = str(addr[0])
        self.port: int = int(addr[1])
        self._thread = threading.Thread(target=self._server.serve_forever, name="travrs-mjpeg", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address (``http://HOST:PORT/``)."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

    @property
    def clients(self) -> int:
        """Streams being served now."""
        return self._clients

    def publish(self, rgb: np.ndarray) -> None:
        """Makes ``rgb`` (``H×W×3`` uint8 RGB, or ``H×W`` grey) the newest
        frame. Encoded at once while a stream is being watched; otherwise
        only kept, and encoded when someone asks for it."""
        a = np.asarray(rgb)
        if a.dtype != np.uint8 or not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)) or 0 in a.shape[:2]:
            raise ValueError(f"rgb: expected a non-empty H×W×3 or H×W uint8 image, got {a.dtype} {a.shape}")
        self.published += 1
        if self._clients:
            jpeg = self._encode(a)
            with self._cond:
                self._jpeg, self._pending = jpeg, None
                self._serial += 1
                self._cond.notify_all()
        else:
            with self._cond:
                self._pending = a

    def close(self) -> None:
        """Stops serving: streams end, the port is freed, and the viewers'
        connections are shut (also one whose viewer stopped reading)."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self._server.shutdown()
        self._server.server_close()
        self._thread.join()
        with self._cond:
            connections = list(self._connections)
        for c in connections:  # a thread waiting in a write to a viewer that reads nothing returns
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:  # closed meanwhile
                pass

    def __enter__(self) -> "MjpegServer":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _encode(self, a: np.ndarray) -> bytes:
        import cv2

        bgr = a if a.ndim == 2 else np.ascontiguousarray(a[:, :, ::-1])
        ok, enc = cv2.imencode(".jpg", bgr, [int(cv2.IMWRITE_JPEG_QUALITY), self.quality])
        if not ok:  # pragma: no cover - OpenCV encodes any uint8 image
            raise RuntimeError("OpenCV could not encode the frame as JPEG")
        return enc.tobytes()

    def _newest(self) -> Optional[bytes]:
        """The newest frame as JPEG (encoding a frame kept unencoded)."""
        with self._cond:
            pending = self._pending
        if pending is not None:
            jpeg = self._encode(pending)
            with self._cond:
                if self._pending is pending:
                    self._jpeg, self._pending = jpeg, None
                    self._serial += 1
                    self._cond.notify_all()
        with self._cond:
            return self._jpeg

    def _next(self, seen: int) -> Tuple[int, Optional[bytes]]:
        """Waits for a frame newer than the ``seen``-th; ``(serial, jpeg)``,
        or ``(seen, None)`` once closing."""
        with self._cond:
            while self._serial <= seen and not self._closing:
                self._cond.wait(0.5)
            if self._closing:
                return seen, None
            return self._serial, self._jpeg

    def _stream(self, h: BaseHTTPRequestHandler, head: bool = False) -> None:
        h.send_response(200)
        h.send_header("Content-Type", f"multipart/x-mixed-replace; boundary={_BOUNDARY.decode()}")
        h.send_header("Cache-Control", "no-store")
        h.end_headers()
        if head:
            return
        with self._cond:
            self._clients += 1
        try:
            self._newest()  # a frame kept while nobody watched is the first one sent
            seen = self._serial - 1 if self._jpeg is not None else 0
            while True:
                seen, jpeg = self._next(seen)
                if jpeg is None:
                    return
                h.wfile.write(b"--" + _BOUNDARY + b"\r\nContent-Type: image/jpeg\r\nContent-Length: "
                              + str(len(jpeg)).encode() + b"\r\n\r\n" + jpeg + b"\r\n")
                h.wfile.flush()
        finally:  # (the viewer gone: Handler.handle)
            with self._cond:
                self._clients -= 1

    def _page(self) -> bytes:
        t = html.escape(self.title)
        return (f"<!doctype html><html><head><meta charset='utf-8'><title>{t}</title></head>"
                f"<body style='margin:0;background:#111;color:#ddd;font-family:sans-serif'>"
                f"<div style='padding:6px'>{t}</div>"
                f"<img src='/stream.mjpg' style='max-width:100%' alt='live overlay'></body></html>").encode()
