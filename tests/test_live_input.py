"""Live inputs: a network stream or a camera device, read until it ends,
``--max-frames`` or Ctrl-C (python/travrs/sources.py ``_live``,
python/travrs/cli/_common.py ``signals_end_input``).

The stream is an HTTP motion-JPEG stream (``multipart/x-mixed-replace``, what
many IP cameras serve) from a server in this process (``stream_helpers``);
frame ``i`` of a connection is a uniform grey of level ``LEVEL_STEP * i``, so
that the frames read can be told apart and checked for order. No camera device is there to
test with: a device takes the same path through OpenCV's V4L2 backend, and
``/dev/null`` checks its refusal.
"""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from stream_helpers import LEVEL_STEP, Stream as _Stream  # noqa: E402
from video_helpers import placed_frames, read_video, timing_stamps  # noqa: E402
from travrs.cli._common import signals_end_input  # noqa: E402
from travrs.sources import InputError, is_live_input, open_source  # noqa: E402

@pytest.fixture
def stream():
    s = _Stream()
    yield s
    s.close()


def _level(img: np.ndarray) -> float:
    return float(img.mean())


def test_live_inputs_are_urls_of_stream_schemes_or_character_devices(tmp_path):
    for name in ("rtsp://camera.local/stream1", "RTSP://10.0.0.2:554/h264", "http://127.0.0.1:8080/video",
                 "udp://@:5000", "srt://host:9000"):
        assert is_live_input(name), name
    (tmp_path / "a.mp4").write_bytes(b"")
    for name in (str(tmp_path / "a.mp4"), "http://", "ftp://host/x", "rtsp:/host", str(tmp_path), "no/such/file"):
        assert not is_live_input(name), name
    if os.path.exists("/dev/null"):
        assert is_live_input("/dev/null")  # a character device, as /dev/video0 is


def test_a_stream_is_read_in_order_with_arrival_stamps(stream):
    src = open_source([stream.url], max_frames=6, every_frame=True)
    assert src.kind == "live" and src.count is None and src.names is None and src.fps > 0
    assert src.description.startswith(f"stream {stream.url}")
    frames = list(src)
    assert [f.index for f in frames] == list(range(6))
    assert [f.name for f in frames] == [f"frame_{i:06d}" for i in range(6)]
    for i, f in enumerate(frames):
        assert f.image.shape == (48, 64, 3) and f.image.dtype == np.uint8 and f.image.flags.c_contiguous
        assert abs(_level(f.image) - LEVEL_STEP * i) <= 3, (i, _level(f.image))
    stamps = [f.stamp for f in frames]  # seconds from the first frame's arrival
    assert stamps[0] == 0.0 and all(b >= a for a, b in zip(stamps, stamps[1:]))
    assert src.warnings == [] and src.stopped is None and src.received == 6
    with pytest.raises(InputError, match="a live input is read once"):
        list(src)


def test_by_default_each_frame_taken_is_the_newest():
    """A taker slower than the input gets the newest frame each time; the
    frames that came meanwhile are dropped, counted, and leave gaps in the
    indices. Deterministic: the taker waits until the whole stream is in.
    (Which frame the first take gets depends on how soon the reader thread
    runs: frame 0, read on opening, or one that came since.)"""
    s = _Stream(frames=8, interval=0.0)
    try:
        src = open_source([s.url])
        it = iter(src)
        first = next(it)
        deadline = time.monotonic() + 30
        while src.received < 8 and time.monotonic() < deadline:  # until the reader has them all
            time.sleep(0.01)
        rest = list(it)
    finally:
        s.close()
    frames = [first] + rest
    for f in frames:  # each the frame its index names
        assert f.name == f"frame_{f.index:06d}" and abs(_level(f.image) - LEVEL_STEP * f.index) <= 3
    assert frames[-1].index == 7  # the newest is left, and only it: the ones between were dropped
    assert len(rest) <= 1 and (first.index == 7) == (not rest)
    assert src.received == 8
    (w,) = src.warnings
    assert w.startswith(f"{s.url}: the stream ended after 8 frames")


@pytest.mark.parametrize("every_frame", [False, True])
def test_stop_ends_the_frames_after_the_current_one(stream, every_frame):
    """Stopped at the third frame taken (by default the newest each time: its
    index depends on how fast the taker is, and must not matter)."""
    src = open_source([stream.url], every_frame=every_frame)
    got = []
    for f in src:
        got.append(f.index)
        if len(got) == 3:
            src.stop("SIGINT")
        assert len(got) <= 3, got  # (a hang guard: the frames must end here)
    assert len(got) == 3 and got == sorted(set(got)) and src.stopped == "SIGINT" and src.warnings == []
    if every_frame:
        assert got == [0, 1, 2]


def test_a_stream_that_ends_says_so():
    s = _Stream(frames=4)
    try:
        src = open_source([s.url], every_frame=True)
        frames = list(src)
    finally:
        s.close()
    assert [round(_level(f.image) / LEVEL_STEP) for f in frames] == [0, 1, 2, 3]
    (w,) = src.warnings
    assert w.startswith(f"{s.url}: the stream ended after 4 frames")


def test_inputs_that_cannot_be_opened_are_refused_at_once(stream, tmp_path):
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(InputError, match=rf"^http://127.0.0.1:{port}/: OpenCV cannot open this stream"):
        open_source([f"http://127.0.0.1:{port}/"])
    if os.path.exists("/dev/null"):
        with pytest.raises(InputError, match="^/dev/null: OpenCV cannot open this camera device"):
            open_source(["/dev/null"])
    with pytest.raises(InputError, match="a camera or stream must be the only INPUT"):
        open_source([stream.url, "a.png"])
    with pytest.raises(InputError, match="--odom-topic: applies to a ROS bag INPUT only"):
        open_source([stream.url], odom_topic="/odom")
    with pytest.raises(InputError, match=rf"^{re.escape(stream.url)}: 64×48 is too small for this method \(at least 80×60\)"):
        open_source([stream.url], min_size=(80, 60))
    (tmp_path / "a.png").write_bytes(b"")
    with pytest.raises(InputError, match="^--every-frame: applies to a live input"):
        open_source([tmp_path / "a.png"], every_frame=True)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_the_first_signal_ends_the_input_and_the_second_interrupts():
    ended = []
    with signals_end_input(ended.append):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.01)  # the handler runs between bytecodes of the main thread
        assert ended == ["SIGINT"]
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    previous = signal.signal(signal.SIGTERM, lambda *a: ended.append("previous SIGTERM handler"))
    try:
        with signals_end_input(ended.append):
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert ended == ["SIGINT", "SIGTERM", "previous SIGTERM handler"]


def _rows(csv: Path) -> int:
    return max(0, len(csv.read_text().splitlines()) - 1)


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ctrl_c_ends_a_live_run_which_finishes_its_outputs(stream, tmp_path, sig):
    """A live input has no end: the first Ctrl-C (or SIGTERM, as a process
    manager sends) ends it, and the run writes its video, timings and
    summary as for a file, and exits 0."""
    out = tmp_path / "o"
    cmd = [sys.executable, "-c", "import sys; from travrs import cli; sys.exit(cli.main(sys.argv[1:]))", "segment", stream.url, "--method", "generative", "--out", str(out),
           "--no-maps", "--no-scores", "--quiet"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and p.poll() is None:  # until a few frames are done
            parts = list(out.glob(".timings.csv.*")) if out.is_dir() else []
            if parts and _rows(parts[0]) >= 5:
                break
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()
        p.send_signal(getattr(signal, sig))
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, stderr
    run = json.loads((out / "run.json").read_text())
    n = run["frames"]
    assert n >= 5 and run["ended_by"] == sig and run["warnings"] == [] and run["received"] >= n
    assert _rows(out / "timings.csv") == n == len(list((out / "masks").iterdir()))
    count, fps = read_video(out / "overlay.mp4")
    # Every frame segmented, and repeats where the stream's frames came further apart than the video's.
    assert count == placed_frames(timing_stamps(out / "timings.csv"), fps) >= n
    assert run["video"] == {"path": str(out / "overlay.mp4"), "fps": fps, "frames": count, "repeats": count - n}
    assert not [q for q in out.rglob("*") if ".part" in q.name]


@pytest.mark.parametrize("every_frame", [False, True])
def test_only_arrival_stamps_place_the_overlay_frames(stream, tmp_path, monkeypatch, every_frame):
    """The newest frame's stamp is its arrival, and places it in the video;
    read frame by frame, a stamp is when the frame was read, and is not
    passed on (whatever the timing, unlike the run below)."""
    from travrs import cli
    from travrs.cli import _common

    given = []
    real = _common.AtomicVideoWriter.write

    def write(self, rgb, stamp=None):
        given.append(stamp)
        return real(self, rgb, stamp)

    monkeypatch.setattr(_common.AtomicVideoWriter, "write", write)
    rc = cli.main(["segment", stream.url, "--method", "generative", "--out", str(tmp_path / "o"), "--no-maps",
                   "--no-scores", "--max-frames", "4", "--quiet"] + (["--every-frame"] if every_frame else []))
    assert rc == 0 and len(given) == 4
    if every_frame:
        assert given == [None] * 4
    else:
        # (The first frame taken may be frame 0, stamped 0, or one that came since.)
        assert all(isinstance(t, float) and t >= 0.0 for t in given) and given == sorted(given)


def test_with_every_frame_the_overlay_video_has_each_frame_once(tmp_path):
    """Read frame by frame, a frame's stamp is when it was read, which lags
    its arrival once segmenting falls behind (here: a figure written per
    frame): placed by those stamps, 0.8 s of stream made a 12 s video. So
    the frames are written one after another at the announced rate."""
    s = _Stream(interval=0.04)
    try:
        out = tmp_path / "o"
        r = subprocess.run([sys.executable, "-m", "travrs", "segment", s.url, "--method", "generative",
                            "--out", str(out), "--every-frame", "--max-frames", "6", "--figures", "1", "--no-maps",
                            "--no-scores", "--json"], capture_output=True, text=True, timeout=120)
    finally:
        s.close()
    assert r.returncode == 0, r.stderr
    count, fps = read_video(out / "overlay.mp4")
    assert (count, fps) == (6, pytest.approx(25.0))
    assert json.loads(r.stdout)["video"]["repeats"] == 0


def test_a_live_runs_overlay_video_plays_in_real_time():
    """A camera slower than the rate it announces (10 frames a second
    against 25; or a run that drops frames because segmenting is slower):
    each frame is repeated until the next one came, so that the video lasts
    as long as the run did instead of playing faster."""
    s = _Stream(interval=0.1)
    try:
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "o"
            r = subprocess.run([sys.executable, "-m", "travrs", "segment", s.url, "--method", "generative",
                                "--out", str(out), "--max-frames", "8", "--no-maps", "--no-scores",
                                "--json"], capture_output=True, text=True, timeout=120)
            assert r.returncode == 0, r.stderr
            stamps = timing_stamps(out / "timings.csv")
            count, fps = read_video(out / "overlay.mp4")
    finally:
        s.close()
    assert fps == pytest.approx(25.0) and len(stamps) == 8
    # The video lasts at least as long as the run, the frames placed as the
    # reference places them (exactly as long, unless two frames of FFmpeg's
    # start-up burst were taken within one frame time: then the later one is
    # early, written next, never dropped).
    assert count == placed_frames(stamps, fps) >= round((stamps[-1] - stamps[0]) * fps) + 1
    # The frames after the first few (which FFmpeg reads in a burst while it
    # probes the stream) came 0.1 s apart, 2.5 frames of video each.
    assert stamps[-1] - stamps[0] > 0.3 and count > 8 + 4


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_a_second_ctrl_c_while_the_run_finishes_leaves_nothing_written_after_it(stream, tmp_path, monkeypatch):
    """Ctrl-C, then Ctrl-C again while the run is still writing the frames
    it segmented: the command returns 130 only once its writer thread has
    stopped, so that no file is written after it returned and no part file
    (video, timings, mask) is left. In process, so that the second signal
    lands at a known point: while the first frame's mask is being written."""
    from travrs import cli
    from travrs import io as tio
    from travrs.cli import _common

    out = tmp_path / "o"
    closes = []
    second_close = threading.Event()
    real_init, real_close = _common.BackgroundWriter.__init__, _common.BackgroundWriter.close

    def init(self, write, depth=4):
        real_init(self, write, 1000)  # the first write waits below: the loop must not wait on it

    def close(self):
        closes.append(1)
        if len(closes) == 2:  # the clean-up's, after the second Ctrl-C cut the first one short
            second_close.set()
        return real_close(self)

    monkeypatch.setattr(_common.BackgroundWriter, "__init__", init)
    monkeypatch.setattr(_common.BackgroundWriter, "close", close)
    real_write_image = tio.write_image
    writes = []

    def write_image(path, img):
        writes.append(path)
        if len(writes) == 1:
            os.kill(os.getpid(), signal.SIGINT)  # ends the input
            deadline = time.monotonic() + 30
            while not closes and time.monotonic() < deadline:  # the run is finishing its outputs
                time.sleep(0.01)
            os.kill(os.getpid(), signal.SIGINT)  # interrupts
            second_close.wait(30)
        return real_write_image(path, img)

    monkeypatch.setattr(tio, "write_image", write_image)
    rc = cli.main(["segment", stream.url, "--method", "generative", "--out", str(out), "--no-maps", "--no-scores",
                   "--quiet"])
    when_returned = {q: q.stat().st_mtime_ns for q in out.rglob("*") if q.is_file()}
    deadline = time.monotonic() + 30  # (a writer thread still running would show here)
    while any(t.name == "travrs-writer" for t in threading.enumerate()) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert rc == 130 and len(closes) >= 2
    now = {q: q.stat().st_mtime_ns for q in out.rglob("*") if q.is_file()}
    assert now == when_returned  # nothing written after the command returned
    assert not [q for q in now if ".part" in q.name]
    assert not (out / "timings.csv").exists() and not (out / "overlay.mp4").exists()
    # The frames segmented are kept, each complete; the first taken is the newest when it was taken,
    # frame 0 or a later one (the reader thread may have had several by then).
    assert writes and writes[0].parent == out / "masks" and writes[0].is_file()


def test_a_ctrl_c_while_the_video_is_finished_still_deletes_the_other_part_files(stream, tmp_path, monkeypatch):
    """Ctrl-C while the overlay video is being released (the last step of a
    run that ended): the video is deleted, and so are the timings'
    part file; the exit code is 130."""
    from travrs import cli
    from travrs.cli import _common

    real_close = _common.AtomicVideoWriter.close

    def close(self, ok=True):
        real_close(self, False)
        raise KeyboardInterrupt  # as a Ctrl-C in the middle of the release

    monkeypatch.setattr(_common.AtomicVideoWriter, "close", close)
    out = tmp_path / "o"
    rc = cli.main(["segment", stream.url, "--method", "generative", "--out", str(out), "--no-maps", "--no-scores",
                   "--max-frames", "3", "--quiet"])
    assert rc == 130
    files = [q.relative_to(out) for q in out.rglob("*") if q.is_file()]
    assert len(files) == 3 and all(q.parent.name == "masks" and q.name.startswith("frame_") for q in files), files


def test_a_live_input_not_read_after_all_is_released_by_close(stream):
    src = open_source([stream.url])
    assert stream.wait_connections(1)  # opened, its first frame read to check it
    src.close()
    assert stream.wait_connections(0)  # the capture let go of the stream
    src.close()  # idempotent
    with pytest.raises(InputError, match="a live input is read once"):
        list(src)
    with open_source([stream.url]) as src:
        assert next(iter(src)).image.shape == (48, 64, 3)  # (the newest frame: 0, or one that came since)
    assert stream.wait_connections(0)


def test_a_run_refused_after_the_live_input_is_opened_releases_it(stream, tmp_path):
    """The input is opened (and checked) first; a later check that refuses
    the run (here --serve on a port in use) must not leave the camera or
    stream held open by the process."""
    from travrs import cli
    from travrs.mjpeg import MjpegServer

    with MjpegServer() as taken:
        rc = cli.main(["segment", stream.url, "--method", "generative", "--out", str(tmp_path / "o"),
                       "--serve", f"127.0.0.1:{taken.port}", "--quiet"])
    assert rc == 2 and not (tmp_path / "o").exists()
    assert stream.wait_connections(0), "the stream is still read by the process"


def test_stopping_a_stalled_stream_does_not_wait_for_its_read_timeout(monkeypatch):
    """The camera froze (the connection is open, no frame comes) and the
    user presses Ctrl-C: the frames end at once, not when the read in
    progress times out (LIVE_TIMEOUT_S, 10 s; here made longer than the
    test's hang guard); the reader thread lets go of the capture itself
    once its read returns."""
    import threading

    from travrs import sources

    monkeypatch.setattr(sources, "LIVE_TIMEOUT_S", 600.0)
    s = _Stream(frames=30)  # enough for FFmpeg to open it, then it stalls
    unstall = threading.Event()
    real = s.server.RequestHandlerClass._frames

    def stalling(self):
        real(self)
        unstall.wait(60)  # open, silent

    monkeypatch.setattr(s.server.RequestHandlerClass, "_frames", stalling)
    try:
        src = open_source([s.url])
        it = iter(src)
        next(it)
        deadline = time.monotonic() + 30
        while src.received < 30 and time.monotonic() < deadline:  # the reader is now in the stalled read
            time.sleep(0.01)
        rest = []
        src.stop("SIGINT")
        reader = threading.Thread(target=lambda: rest.extend(it), daemon=True)
        reader.start()
        reader.join(30)  # a hang guard: the frames end at once
        ended = not reader.is_alive()
    finally:
        unstall.set()
        assert s.wait_connections(0)  # released by the reader thread once its read returned
        s.close()
    assert ended, "the frames waited for the stalled read"
    assert src.stopped == "SIGINT" and src.warnings == []


@pytest.mark.parametrize("every_frame", [False, True])
def test_a_stream_that_stalls_ends_with_one_warning_and_no_opencv_lines(monkeypatch, capfd, every_frame):
    """No frame for LIVE_TIMEOUT_S (made 1 s here): the frames end with
    travrs's warning, and OpenCV's own "[ WARN:...] Stream timeout
    triggered" line stays off stderr."""
    import threading

    from travrs import sources

    monkeypatch.setattr(sources, "LIVE_TIMEOUT_S", 1.0)
    s = _Stream(frames=30)
    unstall = threading.Event()
    real = s.server.RequestHandlerClass._frames

    def stalling(self):
        real(self)
        unstall.wait(60)

    monkeypatch.setattr(s.server.RequestHandlerClass, "_frames", stalling)
    try:
        src = open_source([s.url], every_frame=every_frame)
        frames = list(src)
    finally:
        unstall.set()
        s.close()
    assert frames and src.stopped is None
    (w,) = src.warnings
    assert "no frame for 1 s" in w
    assert "WARN" not in capfd.readouterr().err


@pytest.mark.skipif(not os.path.exists("/dev/null"), reason="needs a character device")
def test_a_camera_device_is_opened_without_open_parameters(monkeypatch):
    """OpenCV's V4L2 backend takes no open parameters: it applies them as
    properties (cv::applyParametersFallback), V4L2's setProperty refuses the
    timeouts, and the open fails, for every camera. So a device is opened
    with none; the FFmpeg timeouts are for streams. (No camera here: the
    call is recorded.)"""
    calls = []
    real = cv2.VideoCapture

    def recording(*args):
        calls.append(args)
        return real()  # not opened

    monkeypatch.setattr(cv2, "VideoCapture", recording)
    with pytest.raises(InputError, match="cannot open this camera device"):
        open_source(["/dev/null"])
    ((name, api, *params),) = calls
    assert name == "/dev/null" and params == []


GST_PIPELINE = ("videotestsrc num-buffers=12 pattern=ball ! video/x-raw,width=64,height=48,framerate=25/1 "
                "! videoconvert ! appsink")


def test_gstreamer_pipelines_are_live_inputs(tmp_path):
    from travrs.sources import is_gstreamer_pipeline

    for name in [GST_PIPELINE, "nvarguscamerasrc ! video/x-raw(memory:NVMM),width=1280,height=720 ! nvvidconv "
                 "! video/x-raw,format=BGRx ! videoconvert ! appsink drop=true max-buffers=1", "v4l2src!appsink"]:
        assert is_gstreamer_pipeline(name) and is_live_input(name), name
    for name in ["videotestsrc ! autovideosink", "appsink", "rtsp://cam/stream", "frames/", "a!b.png"]:
        assert not is_gstreamer_pipeline(name), name
    odd = tmp_path / "x ! appsink"  # a file of that name is a file
    odd.write_bytes(b"")
    assert not is_gstreamer_pipeline(str(odd)) and not is_live_input(str(odd))


def test_gstreamer_support_is_read_from_the_registry_or_the_build_information():
    from types import SimpleNamespace

    from travrs.sources import _has_gstreamer

    def fake(has=None, build="  GStreamer:                   NO\n"):
        registry = SimpleNamespace(hasBackend=lambda api: has == api) if has is not None else SimpleNamespace()
        return SimpleNamespace(CAP_GSTREAMER=1800, videoio_registry=registry, getBuildInformation=lambda: build)

    assert _has_gstreamer(fake(has=1800)) and not _has_gstreamer(fake(has=0))
    assert _has_gstreamer(fake(build="Video I/O:\n    GStreamer:                   YES (1.22.0)\n"))
    assert not _has_gstreamer(fake()) and not _has_gstreamer(fake(build="no such line"))


def test_a_pipeline_without_gstreamer_in_opencv_is_refused_at_once(tmp_path):
    from travrs.sources import _has_gstreamer

    if _has_gstreamer(cv2):
        pytest.skip("this OpenCV has GStreamer")
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "travrs", "segment", GST_PIPELINE, "--method", "generative",
                        "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr == (f"travrs segment: {GST_PIPELINE}: a GStreamer pipeline, but this OpenCV ({cv2.__version__}) "
                        "was built without GStreamer (the PyPI wheels are): use an OpenCV built with it (JetPack's "
                        "or the distribution's python3-opencv), or a V4L2 device such as /dev/video0\n")
    assert not out.exists()


def _python_with_gstreamer():
    """A Python on this machine whose OpenCV has GStreamer (the PyPI wheels'
    has not; Debian's python3-opencv has), or None."""
    import shutil

    probe = "import cv2, numpy, yaml; raise SystemExit(0 if cv2.videoio_registry.hasBackend(cv2.CAP_GSTREAMER) else 1)"
    for exe in ["/usr/bin/python3", shutil.which("python3")]:
        # Run as itself, not as the tests' venv (whose OpenCV is PyPI's), even where that venv was made from it.
        if exe and os.path.exists(exe):
            try:
                if subprocess.run([exe, "-c", probe], capture_output=True, timeout=60).returncode == 0:
                    return exe
            except (OSError, subprocess.TimeoutExpired):
                pass
    return None


def test_a_gstreamer_pipeline_is_segmented_end_to_end(tmp_path):
    """A real pipeline (videotestsrc, 12 frames) through an OpenCV built
    with GStreamer, the travrs package under test on its path: every frame
    segmented, the pipeline's end said once, the outputs complete."""
    import travrs

    exe = _python_with_gstreamer()
    if exe is None:
        pytest.skip("no Python on this machine has an OpenCV with GStreamer (apt install python3-opencv "
                    "gstreamer1.0-plugins-base python3-yaml python3-matplotlib python3-tqdm)")
    out = tmp_path / "o"
    # The package alone on the path (a wheel's site-packages would bring its own OpenCV, without GStreamer).
    only = tmp_path / "path"
    only.mkdir()
    (only / "travrs").symlink_to(Path(travrs.__file__).resolve().parent, target_is_directory=True)
    r = subprocess.run([exe, "-m", "travrs", "segment", GST_PIPELINE, "--method", "generative", "--every-frame",
                        "--out", str(out), "--no-maps", "--no-scores", "--json"], capture_output=True, text=True,
                       timeout=120, env={**os.environ, "PYTHONPATH": str(only)})
    assert r.returncode == 0, r.stderr
    run = json.loads(r.stdout)
    assert run["frames"] == run["received"] == 12 and run["input"].startswith("GStreamer pipeline videotestsrc")
    assert run["warnings"] == [f"{GST_PIPELINE}: the GStreamer pipeline ended after 12 frames (the end of its "
                               "stream, or an error)"]
    assert len(list((out / "masks").iterdir())) == 12
    assert read_video(out / "overlay.mp4") == (12, pytest.approx(25.0))


class _FakePipeline:
    """A GStreamer pipeline as OpenCV's capture of it behaves, without
    GStreamer: ``frames`` images (``make(i)``, default 64×48 BGR of level
    10 i), the first read on opening; then ``end`` (``"stall"``: the read
    blocks until ``unstall`` is set, as OpenCV 4.6's does, for it has no
    read timeout for GStreamer; ``"eos"``: the read fails)."""

    def __init__(self, monkeypatch, frames, end="stall", make=None, height=48):
        from travrs import sources

        self.frames, self.end, self.height = frames, end, height
        self.make = make or (lambda i: np.full((48, 64, 3), 10 * i, np.uint8))
        self.reads = 0
        self.stalled = threading.Event()
        self.unstall = threading.Event()
        self.released = threading.Event()
        monkeypatch.setattr(sources, "_has_gstreamer", lambda cv2: True)
        monkeypatch.setattr(cv2, "VideoCapture", lambda *args: self)

    def isOpened(self):
        return True

    def read(self):
        self.reads += 1
        if self.reads <= self.frames:
            return True, self.make(self.reads - 1)
        if self.end == "stall":
            self.stalled.set()
            self.unstall.wait(60)
        return False, None

    def get(self, prop):
        return {cv2.CAP_PROP_FPS: 25.0, cv2.CAP_PROP_FRAME_WIDTH: 64.0, cv2.CAP_PROP_FRAME_HEIGHT: float(self.height)}.get(prop, 0.0)

    def release(self):
        self.released.set()


FAKE_PIPELINE = "fakesrc ! video/x-raw,format=BGR ! appsink"


@pytest.mark.parametrize("every_frame", [False, True])
def test_a_pipeline_that_stalls_ends_at_the_first_stop(monkeypatch, every_frame):
    """A GStreamer read has no timeout, so a stalled pipeline ends only when
    stopped (Ctrl-C), also when read frame by frame: with --every-frame the
    read used to block the main thread, where neither the first Ctrl-C nor
    the second could reach it."""
    cap = _FakePipeline(monkeypatch, frames=2)
    src = open_source([FAKE_PIPELINE], every_frame=every_frame)
    got = []
    # Stopped once the read after the two frames stalls (as a Ctrl-C's handler calls stop).
    threading.Thread(target=lambda: cap.stalled.wait(60) and src.stop("SIGINT"), daemon=True).start()
    taker = threading.Thread(target=lambda: got.extend(f.index for f in src), daemon=True)
    taker.start()
    try:
        taker.join(30)  # a hang guard: the frames end at once
        ended = not taker.is_alive()
    finally:
        cap.unstall.set()
    assert ended, "the frames waited for the stalled read"
    # Frame by frame both frames (the stall comes only when a third is asked for); by default the
    # newest each time, and the stop may come before frame 1 is taken.
    assert got == [0, 1] if every_frame else got in ([0], [1], [0, 1])
    assert src.stopped == "SIGINT" and src.warnings == [] and src.received == 2
    assert cap.released.wait(30)  # by the reader, once its read returned


@pytest.mark.parametrize("frame, what", [
    # 64×48 I420 or NV12: the Y plane's 48 rows, then 24 of chroma, one channel
    (np.zeros((72, 64), np.uint8), "a uint8 array of shape (72, 64) for 64×48 frames"),
    (np.zeros((48, 64, 2), np.uint8), "a uint8 array of shape (48, 64, 2) for 64×48 frames"),  # YUY2, UYVY
    (np.zeros((48, 64), np.uint16), "a uint16 array of shape (48, 64) for 64×48 frames"),  # GRAY16_LE
], ids=["I420", "YUY2", "GRAY16_LE"])
def test_a_pipeline_whose_frames_opencv_leaves_unconverted_is_refused_at_once(monkeypatch, frame, what):
    """OpenCV's GStreamer backend hands over what the appsink gets when it is
    not BGR or grey (OpenCV 4.6 with a pipeline ending in format=I420 !
    appsink gives a 72×64 array for 64×48 frames): segmented as grey, a
    planar YUV frame was a wrong image half as tall again; a packed one
    failed at the first frame with OpenCV's own error."""
    _FakePipeline(monkeypatch, frames=3, end="eos", make=lambda i: frame)
    with pytest.raises(InputError) as e:
        open_source([FAKE_PIPELINE])
    assert str(e.value) == (f"{FAKE_PIPELINE}: OpenCV hands over its frames unconverted ({what}), not as 8-bit BGR, "
                            "BGRx or grey: end the pipeline with `videoconvert ! video/x-raw,format=BGR ! appsink`")


def test_a_pipelines_bgrx_and_grey_frames_are_read_as_rgb(monkeypatch):
    bgrx = np.zeros((48, 64, 4), np.uint8)
    bgrx[..., 0], bgrx[..., 1], bgrx[..., 2], bgrx[..., 3] = 10, 20, 30, 255  # B, G, R, x
    grey = np.full((48, 64), 70, np.uint8)
    _FakePipeline(monkeypatch, frames=2, end="eos", make=lambda i: [bgrx, grey][i])
    a, b = list(open_source([FAKE_PIPELINE], every_frame=True))
    assert a.image.shape == b.image.shape == (48, 64, 3)
    assert a.image[0, 0].tolist() == [30, 20, 10] and b.image[0, 0].tolist() == [70, 70, 70]


def test_a_real_pipeline_of_i420_frames_is_refused_at_once(tmp_path):
    """Through OpenCV 4.6's GStreamer backend, 64×48 I420 frames come as a
    72×64 array (see the test above); the refusal is one line, nothing
    written."""
    import travrs

    exe = _python_with_gstreamer()
    if exe is None:
        pytest.skip("no Python on this machine has an OpenCV with GStreamer")
    pipeline = "videotestsrc num-buffers=3 ! video/x-raw,format=I420,width=64,height=48 ! appsink"
    only = tmp_path / "path"
    only.mkdir()
    (only / "travrs").symlink_to(Path(travrs.__file__).resolve().parent, target_is_directory=True)
    out = tmp_path / "o"
    r = subprocess.run([exe, "-m", "travrs", "segment", pipeline, "--method", "generative", "--out", str(out)],
                       capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(only)})
    assert r.returncode == 2
    assert r.stderr.endswith(f"travrs segment: {pipeline}: OpenCV hands over its frames unconverted (a uint8 array of "
                             "shape (72, 64) for 64×48 frames), not as 8-bit BGR, BGRx or grey: end the pipeline with "
                             "`videoconvert ! video/x-raw,format=BGR ! appsink`\n")
    assert not out.exists()


@pytest.mark.parametrize("every_frame", [False, True])
def test_the_end_of_a_pipeline_is_not_said_to_be_a_timeout(monkeypatch, every_frame):
    """A GStreamer read has no timeout (OpenCV 4.6): a pipeline ends at its
    end of stream or an error, and the warning said "or no frame for 10 s"."""
    _FakePipeline(monkeypatch, frames=3, end="eos")
    src = open_source([FAKE_PIPELINE], every_frame=every_frame)
    frames = list(src)
    assert frames[-1].index == 2 and src.received == 3
    assert src.warnings == [f"{FAKE_PIPELINE}: the GStreamer pipeline ended after 3 frames (the end of its stream, "
                            "or an error)"]


@pytest.mark.parametrize("name", ["videotestsrc ! autovideosink", "v4l2src ! video/x-raw,width=640 ! xvimagesink",
                                  "filesrc location=drive.mp4 ! decodebin ! videoconvert ! autovideosink"])
@pytest.mark.parametrize("every_frame", [False, True])
def test_a_pipeline_that_does_not_end_in_appsink_is_named_as_such(name, every_frame):
    """A gst-launch line copied as it is ends in a display sink: it was
    refused as "no such file" (or, with --every-frame, as not a live
    input), which says nothing of what is wrong with it."""
    with pytest.raises(InputError) as e:
        open_source([name], every_frame=every_frame)
    assert str(e.value) == (f"{name}: no such file, and not a GStreamer pipeline travrs reads (its last element "
                            "must be an appsink: … ! videoconvert ! appsink)")


@pytest.mark.parametrize("sink, named", [("appsink name=frames", "frames"), ("appsink sync=false name='cam'", "cam")])
def test_a_pipeline_whose_appsink_opencv_cannot_find_says_why(monkeypatch, sink, named):
    """OpenCV's GStreamer backend takes the element whose name contains
    "appsink" (or "opencvsink") for its sink: one named otherwise is not
    found, and the open fails (OpenCV 4.6: `... ! appsink name=x` does not
    open, `... ! appsink name=appsink_x` does), which the generic "cannot
    open this GStreamer pipeline" left to guess."""
    from travrs import sources

    monkeypatch.setattr(sources, "_has_gstreamer", lambda cv2: True)
    monkeypatch.setattr(cv2, "VideoCapture", lambda *args: _Unopened())
    name = f"videotestsrc ! videoconvert ! {sink}"
    with pytest.raises(InputError) as e:
        open_source([name])
    assert str(e.value) == (f"{name}: OpenCV cannot open this GStreamer pipeline or read a frame from it (it finds "
                            f"the appsink by a name containing \"appsink\", and this one is named {named}: leave "
                            "the name out)")
    for fine in ["videotestsrc ! appsink", "videotestsrc ! appsink name=appsink_cam"]:
        with pytest.raises(InputError) as e:
            open_source([fine])
        assert str(e.value) == f"{fine}: OpenCV cannot open this GStreamer pipeline or read a frame from it"


class _Unopened:
    def isOpened(self):
        return False

    def release(self):
        pass
