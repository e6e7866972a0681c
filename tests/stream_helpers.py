"""An HTTP motion-JPEG stream served from the test process: the live input
of tests/test_live_input.py and tests/test_mjpeg.py."""

from __future__ import annotations

import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import cv2
import numpy as np

LEVEL_STEP = 12


def frame_jpeg(i: int) -> bytes:
    img = np.full((48, 64, 3), (LEVEL_STEP * i) % 252, np.uint8)
    ok, enc = cv2.imencode(".jpg", img, [int(cv2.IMWRITE_JPEG_QUALITY), 95])
    assert ok
    return enc.tobytes()


class Stream:
    """An MJPEG server on a free local port: ``frames`` frames per
    connection (None: without end), ``interval`` seconds apart;
    ``connections`` counts the connections being served (a reader that
    closed its end is gone at the next frame)."""

    def __init__(self, frames=None, interval=0.01):
        stream = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self):
                with stream.lock:
                    stream.connections += 1
                try:
                    self._frames()
                finally:
                    with stream.lock:
                        stream.connections -= 1

            def _frames(self):
                self.send_response(200)
                self.send_header("Content-Type", "multipart/x-mixed-replace; boundary=frame")
                self.end_headers()
                i = 0
                try:
                    while (stream.frames is None or i < stream.frames) and not stream.closing:
                        b = frame_jpeg(i)
                        self.wfile.write(b"--frame\r\nContent-Type: image/jpeg\r\nContent-Length: %d\r\n\r\n"
                                         % len(b) + b + b"\r\n")
                        self.wfile.flush()
                        i += 1
                        time.sleep(stream.interval)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, *args):
                pass

        self.frames, self.interval, self.closing = frames, interval, False
        self.connections, self.lock = 0, threading.Lock()
        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def wait_connections(self, n, timeout=30):
        """Waits (a hang guard only) until ``n`` connections are served; whether they are."""
        deadline = time.monotonic() + timeout
        while self.connections != n and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.connections == n

    def close(self):
        self.closing = True
        self.server.shutdown()
        self.server.server_close()
