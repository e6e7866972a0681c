"""travrs.mjpeg: the overlays served live as motion JPEG, read back by
OpenCV and urllib as a browser would (python/travrs/mjpeg.py, ``travrs
segment --serve``)."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from stream_helpers import Stream  # noqa: E402
from travrs.mjpeg import MjpegServer  # noqa: E402


def _grey(level: int, shape=(40, 56)) -> np.ndarray:
    img = np.zeros(shape + (3,), np.uint8)
    img[..., 0] = level  # red only: a swap of red and blue would show
    return img


def _publish_until(server, done, levels):
    """Publishes the frames of ``levels`` in turn, every 10 ms, the last one
    again and again once they are all out, until ``done`` is set."""
    i = 0
    while not done.is_set():
        server.publish(_grey(levels[min(i, len(levels) - 1)]))
        i += 1
        time.sleep(0.01)


def test_the_stream_shows_the_newest_frames_in_order():
    """The frames come in the order published: never one older than a
    frame already shown. The published levels rise by 8 a frame, up to 248
    (then stay there): how many frames a viewer skips depends on how the
    threads are scheduled, and must not matter to the test (a cycle of
    levels would repeat one after a skip of a whole cycle)."""
    levels = list(range(40, 249, 8))
    with MjpegServer() as server:
        assert server.url == f"http://127.0.0.1:{server.port}/" and server.port > 0
        done = threading.Event()
        pub = threading.Thread(target=_publish_until, args=(server, done, levels), daemon=True)
        pub.start()
        try:
            cap = cv2.VideoCapture(server.url + "stream.mjpg")
            assert cap.isOpened()
            got = []
            for _ in range(12):
                ok, bgr = cap.read()
                assert ok
                got.append(bgr)
            cap.release()
        finally:
            done.set()
            pub.join()
    reds = []
    for bgr in got:
        assert bgr.shape == (40, 56, 3)
        r, g, b = (float(bgr[..., c].mean()) for c in (2, 1, 0))
        assert g < 4 and b < 4  # the red channel came back as red
        assert min(abs(r - v) for v in levels) <= 4
        reds.append(r)
    # Never an older frame after a newer one (up to the JPEG's error): a frame may be skipped, never replayed.
    assert all(b >= a - 4 for a, b in zip(reds, reds[1:])), reds


def test_the_page_the_single_frame_and_unknown_paths():
    with MjpegServer(title="travrs <test>") as server:
        page = urllib.request.urlopen(server.url, timeout=10).read().decode()
        assert "<img src='/stream.mjpg'" in page and "travrs &lt;test&gt;" in page
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(server.url + "frame.jpg", timeout=10)
        assert e.value.code == 503  # nothing published yet
        server.publish(_grey(90))  # nobody watches: kept, encoded when asked for
        server.publish(_grey(170))
        jpeg = urllib.request.urlopen(server.url + "frame.jpg", timeout=10).read()
        bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        assert abs(float(bgr[..., 2].mean()) - 170) <= 4
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(server.url + "nope", timeout=10)
        assert e.value.code == 404
        assert server.published == 2


def test_closing_ends_the_streams_and_frees_the_port():
    server = MjpegServer()
    server.publish(_grey(60))
    resp = urllib.request.urlopen(server.url + "stream.mjpg", timeout=10)
    assert resp.headers["Content-Type"].startswith("multipart/x-mixed-replace")
    first = resp.read(200)
    assert first.startswith(b"--travrs-frame\r\nContent-Type: image/jpeg")  # the frame kept is sent at once
    port = server.port
    server.close()
    resp.read()  # returns: the stream has ended
    MjpegServer(port=port).close()  # the port is free again


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match=r"^port: expected an integer in \[0, 65535\]"):
        MjpegServer(port=70000)
    with pytest.raises(ValueError, match=r"^quality: expected an integer in \[1, 100\]"):
        MjpegServer(quality=0)
    with MjpegServer() as server:
        with pytest.raises(ValueError, match="^rgb: expected a non-empty"):
            server.publish(np.zeros((4, 4), np.float32))
        with pytest.raises(OSError):  # the port is taken
            MjpegServer(port=server.port)


_CLI = "import sys; from travrs import cli; sys.exit(cli.main(sys.argv[1:]))"


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_segment_serves_the_overlays_of_a_live_input(tmp_path):
    """End to end: a live stream in, its overlays out, watched while the
    run goes on; Ctrl-C then ends the run, which exits 0."""
    stream = Stream()
    out = tmp_path / "o"
    p = subprocess.Popen([sys.executable, "-c", _CLI, "segment", stream.url, "--method", "generative", "--out",
                          str(out), "--serve", "127.0.0.1:0", "--no-maps", "--no-scores"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = p.stdout.readline()
            if not line:
                break
            lines.append(line)
            m = re.search(r"watch the overlays at (http://127\.0\.0\.1:\d+/)", line)
            url = m.group(1) if m else None
        assert url is not None, (lines, p.poll())
        cap = cv2.VideoCapture(url + "stream.mjpg")
        frames = [cap.read() for _ in range(3)]
        cap.release()
        p.send_signal(signal.SIGINT)
        rest, stderr = p.communicate(timeout=60)
    finally:
        stream.close()
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, stderr
    for ok, bgr in frames:  # the overlay: the 64×48 frame with the caption band
        assert ok and bgr.shape[1] == 64 and bgr.shape[0] >= 48
    run = json.loads((out / "run.json").read_text())
    assert run["served"]["url"] == url and run["served"]["frames"] == run["frames"] >= 3
    assert run["ended_by"] == "SIGINT"


def test_segment_refuses_a_bad_or_taken_address(tmp_path):
    img = tmp_path / "a.png"
    cv2.imwrite(str(img), np.zeros((48, 64, 3), np.uint8))

    def run(*opts):
        return subprocess.run([sys.executable, "-c", _CLI, "segment", str(img), "--method", "generative",
                               "--out", str(tmp_path / "o"), *opts], capture_output=True, text=True, timeout=120)

    r = run("--serve", "nope")
    assert r.returncode == 2 and "--serve: expected [HOST:]PORT" in r.stderr
    with MjpegServer() as taken:
        r = run("--serve", f"127.0.0.1:{taken.port}")
    assert r.returncode == 2 and f"--serve: cannot listen on 127.0.0.1:{taken.port}" in r.stderr
    r = run("--serve", "0", "--no-overlays")
    assert r.returncode == 2 and "--serve: has no effect with --no-overlays" in r.stderr
    assert not (tmp_path / "o").exists()


def _handler_threads():
    """The threads of HTTP servers handling a request now (this module's and any other's)."""
    return {t for t in threading.enumerate() if "process_request_thread" in t.name}


def _until(cond, timeout=30):
    """Polls ``cond`` (a hang guard only); whether it came true."""
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.01)
    return cond()


def test_a_viewer_that_leaves_at_once_prints_nothing(capsys):
    """A viewer that asks for a frame, or the stream, and resets the
    connection before the answer is sent: no traceback on the run's stderr
    (socketserver prints one for any exception a handler lets out)."""
    import socket
    import struct

    frame = np.random.default_rng(0).integers(0, 256, (1500, 2000, 3), dtype=np.uint8)  # megabytes of JPEG
    before = _handler_threads()
    with MjpegServer() as server:
        for path in ("/frame.jpg", "/stream.mjpg", "/"):
            server.publish(frame)
            c = socket.create_connection(("127.0.0.1", server.port))
            c.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close() resets
            c.sendall(f"GET {path} HTTP/1.0\r\n\r\n".encode())
            c.close()
            assert _until(lambda: not (_handler_threads() - before))
    assert capsys.readouterr().err == ""


def test_closing_shuts_a_stream_whose_viewer_stopped_reading():
    """A viewer that stopped reading (a frozen tab) leaves its thread in a
    write; close() must end it too, not leave the thread and the
    connection behind."""
    import socket

    frame = np.random.default_rng(1).integers(0, 256, (1000, 1000, 3), dtype=np.uint8)
    before = _handler_threads()
    server = MjpegServer()
    c = socket.create_connection(("127.0.0.1", server.port))
    try:
        c.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        c.sendall(b"GET /stream.mjpg HTTP/1.0\r\n\r\n")  # and never reads
        assert _until(lambda: server.clients == 1)
        for _ in range(40):  # far more than the sockets' buffers hold: the server's thread now waits in a write
            server.publish(frame)
            time.sleep(0.01)
        server.close()
        assert _until(lambda: server.clients == 0), "the stream's thread still waits on its viewer"
        assert _until(lambda: not (_handler_threads() - before))
    finally:
        c.close()
        server.close()


def test_head_requests_get_the_headers_of_a_get():
    with MjpegServer() as server:
        server.publish(_grey(90))
        for path, kind in (("", "text/html"), ("frame.jpg", "image/jpeg"), ("stream.mjpg", "multipart/x-mixed-replace"),
                           ("frame.jpg?t=1", "image/jpeg")):
            r = urllib.request.urlopen(urllib.request.Request(server.url + path, method="HEAD"), timeout=10)
            assert r.status == 200 and r.headers["Content-Type"].startswith(kind) and r.read() == b"", path
        length = urllib.request.urlopen(urllib.request.Request(server.url + "frame.jpg", method="HEAD"), timeout=10)
        assert int(length.headers["Content-Length"]) == len(urllib.request.urlopen(server.url + "frame.jpg",
                                                                                    timeout=10).read())


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("quiet", ["--json", "--quiet"])
def test_the_address_served_is_said_with_json_or_quiet_too(tmp_path, quiet):
    """With --serve 0 the line `watch the overlays at URL` is the only way
    to learn the port while the run goes on: with --json (stdout is the
    summary's) or --quiet it goes to stderr."""
    stream = Stream()
    p = subprocess.Popen([sys.executable, "-c", _CLI, "segment", stream.url, "--method", "generative", "--out",
                          str(tmp_path / "o"), "--serve", "0", "--no-maps", "--no-scores", quiet],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    guard = threading.Timer(60, p.send_signal, (signal.SIGINT,))  # a hang guard: ends the run if no line comes
    guard.start()
    try:
        line = p.stderr.readline()
        deadline = time.monotonic() + 60  # a hang guard: until a frame is done, so that Ctrl-C ends the input
        while p.poll() is None and time.monotonic() < deadline:
            parts = list((tmp_path / "o").glob(".timings.csv.*")) if (tmp_path / "o").is_dir() else []
            if parts and len(parts[0].read_text().splitlines()) > 1:
                break
            time.sleep(0.05)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        guard.cancel()
        stream.close()
        if p.poll() is None:
            p.kill()
            p.communicate()
    m = re.search(r"watch the overlays at (http://127\.0\.0\.1:\d+/)", line)
    assert m, (line, err)
    assert p.returncode == 0, err
    if quiet == "--json":
        assert json.loads(out)["served"]["url"] == m.group(1)
