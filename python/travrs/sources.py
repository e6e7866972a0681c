"""Frame sources for the command line: image files, folders, videos, ROS bags,
and live inputs (a camera device, a network stream).

:func:`open_source` turns what a user names on the command line into a
:class:`Source`, an iterable of :class:`SourceFrame` (RGB uint8 images with,
for bags, the pose, camera and time stamp that the online adaptation needs).

Everything about the input is checked when the source is opened, before any
output is written: missing files, files that are not images (each image is
opened and verified), an empty folder, a video OpenCV cannot open or read a
frame from, a bag topic that does not exist. Problems are raised as
:class:`InputError` (a ``ValueError``) whose message names the file or the
option; problems found later while reading (a corrupt video frame) are
raised as ``InputError`` too.
"""

from __future__ import annotations

import collections
import itertools
import os
import stat
import sys
import threading
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from ._messages import native_stderr_silenced, one_line
from .io import IMAGE_SUFFIXES, UndecodableImageError, read_image

__all__ = ["InputError", "SourceFrame", "Source", "open_source", "read_checked_image", "check_images", "missing_input",
           "VIDEO_SUFFIXES", "BAG_SUFFIXES", "STREAM_SCHEMES", "is_live_input", "is_gstreamer_pipeline"]

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
#: URL schemes of network streams read as live inputs (by OpenCV's FFmpeg backend).
STREAM_SCHEMES = ("rtsp", "rtsps", "rtmp", "http", "https", "udp", "tcp", "srt")
#: A live input that delivers no frame for this long has ended (a stream:
#: where OpenCV offers the timeouts, 4.6 and later; a camera: V4L2's wait,
#: ``OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT``).
LIVE_TIMEOUT_S = 10.0

PathLike = Union[str, Path]
#: Label files of a labelled folder (``travrs.datasets``): ``NAME_gt.png`` / ``NAME_labels.png`` beside ``NAME.ext``.
LABEL_SUFFIXES = ("_gt", "_labels")


class InputError(ValueError):
    """Bad input: a file, folder, video, bag or topic that cannot be used.
    The message names it."""


@dataclass
class SourceFrame:
    """One input frame.

    Attributes:
        index: position in the source (0-based).
        name: a file-name stem for the outputs: the image file's stem, or
            ``frame_000123`` for videos and bags.
        image: ``H×W×3`` uint8 RGB.
        stamp: seconds (video: index / fps; bag: the header stamp), or None.
        pose: ``(x, y, yaw)`` of the robot base (bags with odometry), or None.
        camera: the :class:`travrs.Camera` (bags), or None.
    """

    index: int
    name: str
    image: np.ndarray
    stamp: Optional[float] = None
    pose: Optional[np.ndarray] = None
    camera: Any = None


class Source:
    """An opened input. ``kind`` is ``"images"``, ``"video"``, ``"rosbag"``
    or ``"live"`` (a camera device, a network stream or a GStreamer
    pipeline, read once, until it ends or :meth:`stop` is called);
    ``count`` the number of frames when known (None otherwise); ``fps`` the
    video's frame rate, the rate a live input announces, or a bag's image
    topic's rate (:func:`travrs.rosbag.topic_rate`), or None; ``timed``
    whether each frame's stamp is when it was taken or arrived (a video's
    index / fps, a bag's header stamp, a live input's arrival when the
    newest frame is taken), so that frames can be placed in real time by
    their stamps: False for a live input read frame by frame
    (``every_frame``), whose stamps are when each frame was read, later than
    its arrival once segmenting falls behind;
    ``T_base_camera`` the bag's extrinsic (or
    None); ``skipped`` the bag frames that had no pose; ``files`` the input
    files read; ``names`` the frames' names (``SourceFrame.name``) as far as
    they are known before reading (a bag's cover every image message, of
    which frames without a pose are skipped; None when the count is
    unknown), for checking the outputs named after them before any is
    written."""

    def __init__(self, kind: str, description: str, count: Optional[int], frames: Any, fps: Optional[float] = None,
                 T_base_camera: Optional[np.ndarray] = None, bag: Any = None,
                 warnings: Optional[List[str]] = None, files: Sequence[Path] = (),
                 names: Optional[Sequence[str]] = None, close: Optional[Callable[[], None]] = None,
                 timed: bool = True) -> None:
        self._close = close
        self.timed = timed
        self.files: List[Path] = list(files)
        self.names: Optional[List[str]] = None if names is None else list(names)
        #: What reading the frames found wrong without stopping (a video
        #: that ended before the frame count its container gives), filled in
        #: as the frames are read.
        self.warnings: List[str] = warnings if warnings is not None else []
        self.kind = kind
        self.description = description
        self.count = count
        self.fps = fps
        self.T_base_camera = T_base_camera
        self._frames = frames
        self._bag = bag
        #: Why the frames ended before the input did (:meth:`stop`'s reason), or None.
        self.stopped: Optional[str] = None
        #: Frames read from a live input so far, those dropped for a newer
        #: one included (None for other inputs).
        self.received: Optional[int] = None

    def stop(self, reason: str = "stopped") -> None:
        """Ends the frames after the one being read: a live input has no end
        of its own (the command line calls this on Ctrl-C). Safe to call from
        a signal handler or another thread; ``reason`` goes to :attr:`stopped`."""
        if self.stopped is None:
            self.stopped = reason

    def close(self) -> None:
        """Releases what the input holds open before it is read (a live
        input's capture, opened by :func:`open_source` to check its first
        frame), for a source that will not be read after all: the command
        line's checks after opening refused something else. Reading the
        frames to their end, or leaving a loop over them, releases it too.
        Idempotent; nothing to do for the other inputs, which open their
        files as they are read. Also a context manager."""
        if self._close is not None:
            close, self._close = self._close, None
            close()

    def __enter__(self) -> "Source":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def has_poses(self) -> bool:
        """Whether the frames carry poses and cameras (a bag with odometry)."""
        return self.T_base_camera is not None

    @property
    def skipped(self) -> list:
        """The bag messages skipped while reading (for a bag source; empty otherwise)."""
        return list(getattr(self._bag, "skipped", []))

    def __iter__(self) -> Iterator[SourceFrame]:
        it = iter(self._frames())
        try:
            while self.stopped is None:
                try:
                    f = next(it)
                except StopIteration:
                    return
                yield f
        finally:  # the reader's files or capture are released (a live input's: see _NewestFrame.close), also when stopped
            close = getattr(it, "close", None)
            if close is not None:
                close()

    def __repr__(self) -> str:
        return f"Source({self.kind}: {self.description})"


def _is_ros2_dir(p: Path) -> bool:
    return p.is_dir() and (p / "metadata.yaml").is_file()


def _check_size(p: PathLike, w: int, h: int, min_size: Optional[Tuple[int, int]]) -> None:
    if min_size is not None and (w < min_size[0] or h < min_size[1]):
        raise InputError(f"{p}: {w}×{h} is too small for this method (at least {min_size[0]}×{min_size[1]})")


def missing_input(p: Path, what: str = "no such file") -> InputError:
    """The error for a file that is not there: a link to nowhere is named as
    such ("no such file" would puzzle whoever sees it listed), and so is a
    folder where a file is expected; ``what`` otherwise."""
    if os.path.islink(p) and not os.path.exists(p):
        return InputError(f"{p}: a symbolic link that leads nowhere (dangling or a loop)")
    if os.path.isdir(p):
        return InputError(f"{p}: is a folder, expected a file")
    return InputError(f"{p}: {what}")


def _input_error(p: Path, e: Exception) -> InputError:
    """``e`` as an input error about ``p``, the path said once."""
    msg = str(e)
    return InputError(msg if msg.startswith(str(p)) else f"{p}: {msg}")


def read_checked_image(p: Path, min_size: Optional[Tuple[int, int]] = None) -> np.ndarray:
    """Reads an image file named on the command line (an input, or an option
    such as ``--reference``) as ``read_image`` does, checking it the one way
    every such file is checked: decoded by OpenCV, the decoder that reads
    the frames, with the decoders' own lines kept off stderr, and of at least
    ``min_size = (W, H)``. When OpenCV cannot decode it at all, PIL's
    verdict names what the file is; a file cut short or of a pixel type
    travrs does not take is reported in ``read_image``'s words, which say
    more. (PIL alone would pass a truncated JPEG or a float TIFF that OpenCV
    then rejects.)

    Raises:
        InputError: the file is missing, a folder, not a readable image or
            too small; the message begins with the path.
    """
    if not p.is_file():
        raise missing_input(p)
    try:
        with native_stderr_silenced():  # a damaged file's decoder speaks for itself (libpng: "IDAT: ...")
            img = read_image(p)
    except (OSError, ValueError) as e:
        raise _unreadable_image(p, e) from None
    _check_size(p, img.shape[1], img.shape[0], min_size)
    return img


#: Most threads that :func:`check_images` decodes on.
MAX_CHECK_THREADS = 8


def check_images(paths: Sequence[Path], min_size: Optional[Tuple[int, int]] = None,
                 threads: Optional[int] = None) -> None:
    """Checks every file of ``paths`` as :func:`read_checked_image` does,
    without keeping the images, and raises the error of the first bad file
    in their order.

    The files are decoded ``threads`` at a time (default: one per CPU this
    process may use, at most :data:`MAX_CHECK_THREADS`; OpenCV's decoders
    release the GIL), at most twice as many ahead of the file whose verdict
    is awaited, so that a folder of thousands of images is checked in a
    fraction of the time one decode after another took, before anything is
    written. The decoders' own lines are kept off stderr for the whole
    check.

    Raises:
        InputError: as :func:`read_checked_image`, for the first bad file.
    """
    paths = list(paths)
    if threads is None:
        threads = min(_usable_cpus(), MAX_CHECK_THREADS)
    threads = max(1, min(int(threads), len(paths)))

    def size(p: Path) -> Tuple[int, int]:
        img = read_image(p)
        return img.shape[1], img.shape[0]

    if threads == 1:
        for p in paths:
            read_checked_image(p, min_size)
        return
    from concurrent.futures import ThreadPoolExecutor

    # The decoders still running when a bad file stops the check (or Ctrl-C
    # does) are waited for with stderr still silenced.
    with native_stderr_silenced():
        pool = ThreadPoolExecutor(threads, thread_name_prefix="travrs-check")
        try:
            # A few files ahead of the one whose verdict is awaited, in order:
            # a bad file early on stops the check without decoding the rest,
            # and a folder of 100,000 files holds no 100,000 futures.
            ahead: "collections.deque[Any]" = collections.deque()
            todo = iter(paths)
            for p in itertools.islice(todo, 2 * threads):
                ahead.append((p, pool.submit(size, p)))
            while ahead:
                p, f = ahead.popleft()
                if not p.is_file():
                    raise missing_input(p)
                try:
                    w, h = f.result()
                except (OSError, ValueError) as e:
                    raise _unreadable_image(p, e) from None
                _check_size(p, w, h, min_size)
                for q in itertools.islice(todo, 1):
                    ahead.append((q, pool.submit(size, q)))
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _usable_cpus() -> int:
    """The CPUs this process may run on (its affinity, where the system
    says: a container or ``taskset`` limits it), else the machine's."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def _unreadable_image(p: Path, e: Exception) -> InputError:
    """``read_image``'s error ``e`` about ``p`` as the command line reports
    it: when OpenCV cannot decode the file at all, PIL's verdict names what
    it is; otherwise (cut short, a pixel type travrs does not take)
    ``read_image``'s words, which say more."""
    if isinstance(e, UndecodableImageError):
        pil_error = _pil_verdict(p)
        if pil_error is not None:
            return InputError(f"{p}: not a readable image ({type(pil_error).__name__}: {pil_error})")
    return _input_error(p, e)


def _pil_verdict(p: Path) -> Optional[Exception]:
    """PIL's error on verifying the file, or None when it finds nothing
    wrong (or is not installed). Its warnings (``Corrupt EXIF data``) are
    kept off stderr."""
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - PIL comes with matplotlib
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(p) as im:
                im.verify()
    except Exception as e:
        return e
    return None


def _images(paths: List[Path], min_size: Optional[Tuple[int, int]] = None) -> Source:
    check_images(paths, min_size)

    # Names must be unique for the outputs: a.png and a.jpg (or two folders' a.png) get the parent prefixed.
    stems = [p.stem for p in paths]
    names = []
    for p in paths:
        n = p.stem
        if stems.count(n) > 1:
            n = f"{p.parent.name}_{p.stem}{p.suffix.replace('.', '_')}"
        names.append(n)
    if len(set(names)) != len(names):
        names = [f"{i:06d}_{n}" for i, n in enumerate(names)]

    def frames() -> Iterator[SourceFrame]:
        for i, (p, n) in enumerate(zip(paths, names)):
            try:
                img = read_image(p)
            except FileNotFoundError:  # gone since the check
                raise missing_input(p, "no such file (it was there when the run started)") from None
            except (OSError, ValueError) as e:
                raise _input_error(p, e) from None
            yield SourceFrame(i, n, img)

    desc = f"{len(paths)} image{'s' if len(paths) != 1 else ''}"
    return Source("images", desc, len(paths), frames, files=paths, names=names)


def _video(p: Path, max_frames: Optional[int], min_size: Optional[Tuple[int, int]] = None) -> Source:
    import cv2

    if not p.is_file():
        raise missing_input(p)
    # FFmpeg's own complaints ("moov atom not found") would print beside our one-line message.
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    cap = cv2.VideoCapture(str(p))
    ok = cap.isOpened()
    first = cap.read()[1] if ok else None
    fps = float(cap.get(cv2.CAP_PROP_FPS)) if ok else 0.0
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if ok else 0
    cap.release()
    if not ok or first is None:
        raise InputError(f"{p}: OpenCV cannot open this video or read a frame from it")
    _check_size(p, first.shape[1], first.shape[0], min_size)
    fps = fps if fps > 0 and np.isfinite(fps) else 30.0
    count = n if n > 0 else None
    if max_frames is not None and count is not None:
        count = min(count, max_frames)

    warnings: List[str] = []

    def frames() -> Iterator[SourceFrame]:
        cap = cv2.VideoCapture(str(p))
        try:
            i = 0
            while max_frames is None or i < max_frames:
                ok, f = cap.read()
                if not ok:
                    # A truncated or damaged file ends early: say so. One
                    # frame short is not truncation: OpenCV's frame count
                    # is an estimate from the container (duration × fps for
                    # some) that can be one too high.
                    if count is not None and i < count - 1:
                        warnings.append(f"{p}: the video ended after {i} of the {count} frames its container "
                                        "announces (a truncated or damaged file?)")
                    break
                yield SourceFrame(i, _frame_name(i), np.ascontiguousarray(cv2.cvtColor(f, cv2.COLOR_BGR2RGB)), i / fps)
                i += 1
        finally:
            cap.release()

    return Source("video", f"video {p.name} ({fps:g} fps)", count, frames, fps=fps, warnings=warnings, files=[p],
                  names=None if count is None else _frame_names(count))


def is_live_input(name: str) -> bool:
    """Whether ``name``, as typed on a command line, is a live input: a
    network stream URL (``STREAM_SCHEMES``, e.g. ``rtsp://camera/stream``),
    a character device (a V4L2 camera, ``/dev/video0``) or a GStreamer
    pipeline (:func:`is_gstreamer_pipeline`)."""
    scheme, sep, rest = str(name).partition("://")
    if sep and rest and scheme.lower() in STREAM_SCHEMES:
        return True
    if is_gstreamer_pipeline(name):
        return True
    try:
        return stat.S_ISCHR(os.stat(name).st_mode)
    except (OSError, ValueError):
        return False


def is_gstreamer_pipeline(name: str) -> bool:
    """Whether ``name`` is a GStreamer pipeline description, as OpenCV's
    GStreamer backend opens it: elements joined by ``!`` and ending in an
    ``appsink`` (a Jetson's CSI camera: ``nvarguscamerasrc ! … ! appsink``),
    and not the name of an existing file."""
    last = _last_element(name)
    return last is not None and last[:1] == ["appsink"]


def _last_element(name: str) -> Optional[List[str]]:
    """The words of the last element of ``name`` read as a pipeline
    (elements joined by ``!``), or None when it is not one: no ``!``, or
    the name of an existing file."""
    text = str(name)
    if "!" not in text or os.path.lexists(text):
        return None
    return text.rsplit("!", 1)[1].split()


def _appsink_name(pipeline: str) -> Optional[str]:
    """The ``name=`` given to a pipeline's last element, its appsink, or
    None. OpenCV's GStreamer backend takes for its sink the element whose
    name contains ``appsink`` or ``opencvsink`` (an unnamed one is
    ``appsink0``), so one named otherwise is not found and the open fails."""
    for token in (_last_element(pipeline) or [])[1:]:
        if token.startswith("name="):
            return token[len("name="):].strip("\"'")
    return None


def _has_gstreamer(cv2: Any) -> bool:
    """Whether this OpenCV can open GStreamer pipelines (the PyPI wheels
    cannot; JetPack's and Debian's OpenCV can)."""
    registry = getattr(cv2, "videoio_registry", None)
    if registry is not None and hasattr(registry, "hasBackend"):
        return bool(registry.hasBackend(cv2.CAP_GSTREAMER))
    for line in cv2.getBuildInformation().splitlines():  # OpenCV without hasBackend
        if line.strip().startswith("GStreamer:"):
            return "YES" in line.split(":", 1)[1].upper()
    return False


class _NewestFrame:
    """Reads a capture on a thread of its own as fast as it delivers,
    keeping only the newest frame: whoever takes frames slower than they
    come gets the newest each time, not one that waited in a buffer (a
    network stream read slowly also backs up, or loses packets, at its
    sender). ``in_turn``: every frame instead, each read when the one
    before has been taken and the next is asked for (as reading in the
    taker's thread would, but a read that stalls, which for a GStreamer
    pipeline has no timeout, leaves the taker free to stop)."""

    def __init__(self, cap: Any, first: np.ndarray, t0: float, counted: Callable[[int], None],
                 in_turn: bool = False) -> None:
        self._cap = cap
        self._counted = counted  # told the number received after each frame
        self._cond = threading.Condition()
        self._frame: Tuple[int, np.ndarray, float] = (0, first, t0)
        self._taken = -1
        self._in_turn = in_turn
        self._asked = False  # a take() waits for a frame newer than the one taken
        #: Frames read from the input so far.
        self.received = 1
        self.ended = False
        self._quit = False
        self._done = False  # the thread has returned
        self._thread_releases = False  # closed while a read was in progress: the thread releases the capture
        self._error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, name="travrs-live-reader", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        import time

        try:
            while not self._quit:
                if self._in_turn:
                    with self._cond:
                        while not self._quit and not (self._asked and self._taken >= self._frame[0]):
                            self._cond.wait()
                        if self._quit:
                            return
                ok, f = self._cap.read()
                t = time.monotonic()
                with self._cond:
                    if not ok or f is None:
                        self.ended = True
                    else:
                        self._frame = (self.received, f, t)
                        self.received += 1
                        self._counted(self.received)
                    self._cond.notify_all()
                if self.ended:
                    return
        except BaseException as e:  # handed to the taker, who raises it
            with self._cond:
                self._error, self.ended = e, True
                self._cond.notify_all()
        finally:
            with self._cond:
                if self._thread_releases:  # close() was called meanwhile
                    self._cap.release()
                self._done = True
                self._cond.notify_all()

    def take(self, stopped: Callable[[], bool]) -> Optional[Tuple[int, np.ndarray, float]]:
        """The newest frame ``(index, image, arrival time)`` not taken yet,
        waiting for one; None once the input has ended (or ``stopped()``)
        with nothing newer."""
        with self._cond:
            self._asked = True
            self._cond.notify_all()
            try:
                while self._frame[0] <= self._taken and not self.ended and not stopped():
                    self._cond.wait(0.05)  # in short waits, so that a signal handler's stop() is seen
            finally:
                self._asked = False
            if self._error is not None:
                raise self._error
            if self._frame[0] <= self._taken:
                return None
            self._taken = self._frame[0]
            return self._frame

    #: How long :meth:`close` waits for the read in progress (a frame
    #: interval, normally) before leaving the capture to the thread.
    CLOSE_WAIT_S = 1.0

    def close(self) -> None:
        """Stops reading and releases the capture: at once when the read in
        progress returns within ``CLOSE_WAIT_S``; otherwise (a stalled
        stream: a read waits up to ``LIVE_TIMEOUT_S``) the thread releases
        it when its read returns, and the run, stopped by Ctrl-C, does not
        wait for that."""
        with self._cond:
            self._quit = True
            self._cond.notify_all()  # a reader waiting to be asked for the next frame
            if not self._done:  # the thread releases it (also if this wait is cut short by a second Ctrl-C)
                self._thread_releases = True
                self._cond.wait_for(lambda: self._done, self.CLOSE_WAIT_S)
                return
        self._cap.release()


def _live(name: str, max_frames: Optional[int], min_size: Optional[Tuple[int, int]] = None,
          every_frame: bool = False) -> Source:
    """A camera device, network stream or GStreamer pipeline, opened once (a live input cannot
    be rewound) and read until it ends, ``max_frames`` are segmented, or
    :meth:`Source.stop` is called. Its first frame is read on opening, to
    check it. By default the input is read on a thread of its own and each
    frame taken is the newest one (frames that came meanwhile are dropped
    and counted in ``Source.received``; a frame's index is its place among
    those received, so the names show the gaps); ``every_frame`` reads and
    yields every frame in turn instead, however far behind that falls. A
    frame's stamp is the time it arrived, in seconds from the first (with
    ``every_frame``, the time it was read: its arrival only while segmenting
    keeps up, hence ``Source.timed`` False); ``fps`` is the rate the input
    announces (30 when it gives none), used only for the overlay video."""
    import time

    import cv2

    pipeline = is_gstreamer_pipeline(name)
    device = "://" not in name and not pipeline
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    timeouts: List[int] = []
    if pipeline:
        if not _has_gstreamer(cv2):
            raise InputError(f"{name}: a GStreamer pipeline, but this OpenCV ({cv2.__version__}) was built without "
                             "GStreamer (the PyPI wheels are): use an OpenCV built with it (JetPack's or the "
                             "distribution's python3-opencv), or a V4L2 device such as /dev/video0")
        # No open parameters: a backend applies them as properties, and one it
        # refuses fails the open (as V4L2 does).
    elif device:
        # V4L2 takes no open parameters: OpenCV applies them as properties,
        # which V4L2 refuses, and the open fails. Its wait for a frame is
        # this variable's (seconds; read once, when V4L2 is first used).
        os.environ.setdefault("OPENCV_VIDEOIO_V4L_SELECT_TIMEOUT", f"{LIVE_TIMEOUT_S:g}")
    else:
        for prop in ("CAP_PROP_OPEN_TIMEOUT_MSEC", "CAP_PROP_READ_TIMEOUT_MSEC"):  # FFmpeg, OpenCV >= 4.6
            if hasattr(cv2, prop):
                timeouts += [int(getattr(cv2, prop)), int(LIVE_TIMEOUT_S * 1000)]
    if pipeline:
        api = int(cv2.CAP_GSTREAMER)
    elif device and sys.platform.startswith("linux"):
        api = int(getattr(cv2, "CAP_V4L2", 0))
    else:
        api = int(cv2.CAP_ANY)
    with native_stderr_silenced():  # the backends' own complaints beside our one line
        cap: Any = cv2.VideoCapture(name, api, timeouts) if timeouts else cv2.VideoCapture(name, api)
        ok = cap.isOpened()
        ok, first = cap.read() if ok else (False, None)
    what = "GStreamer pipeline" if pipeline else "camera device" if device else "stream"
    if not ok or first is None:
        cap.release()
        why = ""
        sink = _appsink_name(name) if pipeline else None
        if sink is not None and "appsink" not in sink and "opencvsink" not in sink:
            why = (f" (it finds the appsink by a name containing \"appsink\", and this one is named {sink}: leave the "
                   "name out)")
        raise InputError(f"{name}: OpenCV cannot open this {what} or read a frame from it{why}")
    t0 = time.monotonic()
    # The frame size the pipeline negotiated: OpenCV hands over a planar YUV
    # frame (I420, NV12) as one channel of 1.5 times its rows.
    height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)) if pipeline else 0
    width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)) if pipeline else 0

    def unconverted(f: np.ndarray, rows: int = 0) -> Optional[InputError]:
        """Why ``f`` is not a frame OpenCV converted (8-bit BGR, BGRx or grey;
        of ``rows`` rows where given), or None."""
        if (f.dtype == np.uint8 and (f.ndim == 2 or (f.ndim == 3 and f.shape[2] in (3, 4)))
                and not (rows > 0 and f.shape[0] != rows)):
            return None
        size = f" for {width}×{rows} frames" if rows > 0 and width > 0 else ""
        advice = ": end the pipeline with `videoconvert ! video/x-raw,format=BGR ! appsink`" if pipeline else ""
        return InputError(f"{name}: OpenCV hands over its frames unconverted (a {f.dtype} array of shape "
                          f"{tuple(f.shape)}{size}), not as 8-bit BGR, BGRx or grey{advice}")

    try:
        bad = unconverted(first, height)
        if bad is not None:
            raise bad
        _check_size(name, first.shape[1], first.shape[0], min_size)  # not Path(name): it makes rtsp://h/x rtsp:/h/x
    except InputError:
        cap.release()
        raise
    fps = float(cap.get(cv2.CAP_PROP_FPS))
    fps = fps if 0 < fps < 1000 and np.isfinite(fps) else 30.0
    warnings: List[str] = []
    src: Source

    def rgb(f: np.ndarray) -> np.ndarray:
        bad = unconverted(f)  # (a pipeline renegotiated; its size may change)
        if bad is not None:
            raise bad
        if f.ndim == 2:
            return np.ascontiguousarray(cv2.cvtColor(f, cv2.COLOR_GRAY2RGB))
        return np.ascontiguousarray(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))

    reading = False

    def frames() -> Iterator[SourceFrame]:
        nonlocal cap, reading
        if cap is None:
            raise InputError(f"{name}: a live input is read once")
        reading = True
        # OpenCV's own warnings while reading (a read timeout: "[ WARN:0@10.1] global cap_ffmpeg_impl.hpp:...
        # Stream timeout triggered", V4L2's "select() timeout") would print beside the warning travrs gives.
        log = getattr(getattr(cv2, "utils", None), "logging", None)
        log_level: int = log.getLogLevel() if log is not None else 0
        if log is not None:
            log.setLogLevel(min(log_level, log.LOG_LEVEL_ERROR))
        # Read on a thread of its own also frame by frame (every_frame): a
        # read that stalls (a GStreamer pipeline's has no timeout) would hold
        # the main thread, where no Ctrl-C reaches Python.
        reader = _NewestFrame(cap, first, t0, lambda n: setattr(src, "received", n), in_turn=every_frame)
        try:
            n = 0
            while max_frames is None or n < max_frames:
                item = reader.take(lambda: src.stopped is not None)
                if item is None:
                    if src.stopped is None:
                        # A GStreamer read waits for ever: a pipeline ends only at its end of stream or an error.
                        why = ("the end of its stream, or an error" if pipeline else
                               f"closed, unplugged, or no frame for {LIVE_TIMEOUT_S:g} s")
                        warnings.append(f"{name}: the {what} ended after {src.received} frames ({why})")
                    return
                i, f, t = item
                yield SourceFrame(i, _frame_name(i), rgb(f), t - t0)
                n += 1
        finally:
            reader.close()  # releases the capture, or leaves it to its thread
            cap = None
            if log is not None:
                log.setLogLevel(log_level)

    def release_unread() -> None:  # Source.close: a capture whose frames are being read is released by frames()
        nonlocal cap
        if cap is not None and not reading:
            cap.release()
            cap = None

    src = Source("live", f"{what} {name} ({fps:g} fps announced)", None, frames, fps=fps, warnings=warnings,
                 close=release_unread, timed=not every_frame)
    src.received = 1
    return src


def _frame_name(i: int) -> str:
    """The name of frame ``i`` of a video or bag (``SourceFrame.name``)."""
    return f"frame_{i:06d}"


def _frame_names(n: int) -> List[str]:
    """The names of frames 0 … n - 1 of a video or bag."""
    return [_frame_name(i) for i in range(n)]


def _bag_files(p: Path) -> List[Path]:
    """The files of a bag: the file, or those directly in a ROS 2 bag folder."""
    return [p] if not p.is_dir() else sorted(q for q in p.iterdir() if q.is_file())


def _bag_message(p: Path, msg: str, camera_given: bool) -> str:
    """A ``travrs.rosbag`` error in the CLI's words: its arguments become the
    options, and advice about Python arguments the CLI has no option for
    (``camera=``, ``T_base_camera=``) goes; any other message names the bag
    once. ``camera_given``: the camera is ``--camera``'s (else the
    CameraInfo topic's), for a frame size that differs from the camera's,
    up front (the first frame) or in the middle of the bag."""
    for arg, opt in (("image_topic", "--image-topic"), ("odometry_topic", "--odom-topic"),
                     ("camera_info_topic", "--camera-info-topic"), ("base frame", "--base-frame: base frame")):
        if msg.startswith(arg):
            return opt + msg[len(arg):]
    if msg.startswith("camera: calibrated for"):
        # The advice ("pass camera=<camera>.rescaled(W, H)") is about Python.
        opt = "--camera" if camera_given else "--camera-info-topic"
        return opt + ":" + msg[len("camera:"):].split("; pass camera=", 1)[0]
    if msg.startswith("camera: no camera given"):
        return ("--camera-info-topic: needed with --odom-topic (the bag's CameraInfo topic), or --camera FILE"
                + msg[msg.find(" (topics"):])
    if msg.startswith("T_base_camera: not given and the bag has no static transforms"):
        where = msg.split(" on ", 1)[1].split(";")[0] if " on " in msg else "/tf_static"
        return (f"{p}: the bag has no static transforms on {where}, so where the camera sits on the robot is unknown "
                "(online adaptation reads it from there)")
    return str(_input_error(p, ValueError(msg)))


def _bag_rate(p: Path, topic: str) -> Optional[float]:
    """The image topic's rate (:func:`travrs.rosbag.topic_rate`), for the
    overlay video; a bag whose messages cannot be read is an input error."""
    from . import rosbag

    try:
        return rosbag.topic_rate(p, topic)
    except ValueError as e:  # "not a ROS bag that rosbags can read (...)", the path in it
        raise _input_error(p, e) from None


def _bag(p: Path, image_topic: Optional[str], odom_topic: Optional[str], camera_info_topic: Optional[str],
         camera: Any, base_frame: Optional[str], max_frames: Optional[int]) -> Source:
    from . import rosbag

    if camera is not None and camera_info_topic is not None:
        raise InputError("--camera, --camera-info-topic: give one of them (the camera's calibration)")
    if odom_topic is None:  # what serves the poses alone would be ignored without a word
        for option, value, why in (("--camera", camera, "the camera serves online adaptation"),
                                   ("--camera-info-topic", camera_info_topic, "the camera serves online adaptation"),
                                   ("--base-frame", base_frame, "the frame that the odometry's poses are of")):
            if value is not None:
                raise InputError(f"{option}: applies with --odom-topic ({why})")

    if not p.exists():
        raise missing_input(p, "no such file or bag directory")
    try:
        topics = rosbag.list_topics(p)
    except ImportError as e:
        raise InputError(str(e)) from None
    except ValueError as e:  # list_topics's own "not a ROS bag that rosbags can read (...)", the path in it
        raise _input_error(p, e) from None
    except Exception as e:  # anything else rosbags raises for an unreadable bag
        raise InputError(f"{p}: not a ROS bag that rosbags can read ({type(e).__name__}: {one_line(e)})") from None
    if image_topic is None:
        images = [t for t, (m, _) in topics.items() if m in rosbag.IMAGE_TYPES]
        if len(images) != 1:
            raise InputError(
                f"--image-topic: {p} has {len(images)} image topics ({', '.join(sorted(images)) or 'none'}); name one"
            )
        image_topic = images[0]
    if odom_topic is None:
        if image_topic not in topics:
            raise InputError(f"--image-topic: topic {image_topic!r} is not in {p}; topics: {', '.join(sorted(topics))}")
        if topics[image_topic][0] not in rosbag.IMAGE_TYPES:
            raise InputError(f"--image-topic: topic {image_topic!r} carries {topics[image_topic][0]}, not images")
        count = topics[image_topic][1]
        topic = image_topic

        def plain() -> Iterator[SourceFrame]:
            # The bag's own readers: the paths of a ROS 2 directory, and a
            # damaged message named as such.
            try:
                with rosbag._open_bag(p) as reader:
                    for i, (_, t_log, msg) in enumerate(rosbag._messages(reader, p, [topic])):
                        if max_frames is not None and i >= max_frames:
                            break
                        try:
                            img = rosbag.decode_image(msg)
                        except ValueError as e:
                            raise InputError(f"{p} {topic} message {i}: {e}") from None
                        yield SourceFrame(i, _frame_name(i), img, (rosbag._stamp_ns(msg) or t_log) * 1e-9)
            except InputError:
                raise
            except ValueError as e:  # rosbag's "not a ROS bag that rosbags can read (...)"
                raise InputError(str(e)) from None

        n = count if max_frames is None else min(count, max_frames)
        return Source("rosbag", f"bag {p.name}, {topic} (no odometry)", n, plain, fps=_bag_rate(p, topic),
                      files=_bag_files(p), names=_frame_names(n))
    try:
        bag = rosbag.BagSequence(p, image_topic, odom_topic, camera_info_topic, camera=camera, base_frame=base_frame)
        if camera is not None:
            # A calibration file of another image size would fail at the first
            # frame, after outputs are written: try that frame now.
            for _ in bag:
                break
    except ValueError as e:
        raise InputError(_bag_message(p, str(e), camera is not None)) from None

    def posed() -> Iterator[SourceFrame]:
        try:
            for i, f in enumerate(bag):
                if max_frames is not None and i >= max_frames:
                    break
                yield SourceFrame(i, _frame_name(f.index), f.image, f.stamp, f.pose, f.camera)
        except ValueError as e:  # a frame of another size than the camera's, a damaged message, ...
            raise InputError(_bag_message(p, str(e), camera is not None)) from None

    n = topics[image_topic][1]
    return Source("rosbag", f"bag {p.name}, {image_topic} with {odom_topic}", n if max_frames is None else min(n, max_frames),
                  posed, fps=_bag_rate(p, image_topic), T_base_camera=bag.T_base_camera, bag=bag, files=_bag_files(p),
                  # named after their image message, of which those without a pose are skipped
                  names=_frame_names(n))


def open_source(
    inputs: Sequence[PathLike],
    *,
    image_topic: Optional[str] = None,
    odom_topic: Optional[str] = None,
    camera_info_topic: Optional[str] = None,
    camera: Any = None,
    base_frame: Optional[str] = None,
    max_frames: Optional[int] = None,
    min_size: Optional[Tuple[int, int]] = None,
    every_frame: bool = False,
) -> Source:
    """Opens the frames named on a command line.

    ``inputs`` is one or more image files, one folder of images (its image
    files, sorted by name, without the label files ``NAME_gt.png`` /
    ``NAME_labels.png`` of a labelled folder; sub-folders are not searched), one video file
    (``VIDEO_SUFFIXES``, read by OpenCV) or one ROS bag (a ROS 1 ``.bag``
    file or a ROS 2 bag directory or ``.mcap`` / ``.db3`` file, read by
    :mod:`travrs.rosbag`), or one live input (:func:`is_live_input`: a
    network stream URL, a camera device such as ``/dev/video0`` or a
    GStreamer pipeline ending in ``appsink``, read by
    OpenCV until it ends or :meth:`Source.stop`; the newest frame each
    time, or with ``every_frame`` every frame in turn). For a bag, ``image_topic`` may be omitted when the
    bag has a single image topic; with ``odom_topic`` the frames carry
    poses and cameras (``camera_info_topic``, or one ``camera``, a
    ``travrs.Camera``, for every frame; the extrinsic comes from
    ``/tf_static``). The bag options are refused for other inputs, and
    ``camera_info_topic``, ``camera`` and ``base_frame`` without
    ``odom_topic``: they would be ignored. ``min_size = (W, H)``: image files and a video's or live
    input's first frame smaller than this are refused (bag frames are checked as read).

    Raises:
        InputError: anything about the input that makes it unusable; the
            message names the file, folder, video, bag or option.
    """
    if not inputs:
        raise InputError("INPUT: expected at least one image, folder, video, bag, camera or stream")
    if max_frames is not None and max_frames < 1:
        raise InputError(f"--max-frames: expected an integer >= 1, got {max_frames}")
    bag_opts = [o for o, v in (("--image-topic", image_topic), ("--odom-topic", odom_topic),
                               ("--camera-info-topic", camera_info_topic), ("--camera", camera),
                               ("--base-frame", base_frame)) if v is not None]
    live = [str(p) for p in inputs if is_live_input(str(p))]
    if live:
        if len(inputs) > 1:
            raise InputError(f"{live[0]}: a camera or stream must be the only INPUT (got {len(inputs)} inputs)")
        if bag_opts:
            raise InputError(f"{bag_opts[0]}: applies to a ROS bag INPUT only, got {live[0]}")
        return _live(live[0], max_frames, min_size, every_frame)
    for name in map(str, inputs):
        if _last_element(name) is not None:  # a gst-launch line ending in a display sink, most likely
            raise InputError(f"{name}: no such file, and not a GStreamer pipeline travrs reads (its last element "
                             "must be an appsink: … ! videoconvert ! appsink)")
    if every_frame:
        raise InputError(f"--every-frame: applies to a live input (a camera or stream) only, got {inputs[0]}")
    paths = [Path(p) for p in inputs]
    first = paths[0]
    kinds = []
    for p in paths:
        s = p.suffix.lower()
        if _is_ros2_dir(p) or (s in BAG_SUFFIXES):
            kinds.append("rosbag")
        elif p.is_dir():
            kinds.append("folder")
        elif s in VIDEO_SUFFIXES:
            kinds.append("video")
        else:
            kinds.append("image")
    if len(paths) > 1 and any(k != "image" for k in kinds):
        bad = next(p for p, k in zip(paths, kinds) if k != "image")
        raise InputError(f"{bad}: a folder, video or bag must be the only INPUT (got {len(paths)} inputs)")
    if kinds[0] != "rosbag" and bag_opts:
        raise InputError(f"{bag_opts[0]}: applies to a ROS bag INPUT only, got {first}")
    if kinds[0] == "rosbag":
        return _bag(first, image_topic, odom_topic, camera_info_topic, camera, base_frame, max_frames)
    if kinds[0] == "video":
        return _video(first, max_frames, min_size)
    if kinds[0] == "folder":
        files = sorted(q for q in first.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_SUFFIXES)
        # A labelled folder (travrs.datasets) keeps NAME_gt.png / NAME_labels.png beside NAME.ext: labels are not frames.
        stems = {q.stem for q in files}
        labels = [q for q in files if any(q.stem.endswith(s) and q.stem[: -len(s)] in stems for s in LABEL_SUFFIXES)]
        files = [q for q in files if q not in labels]
        if not files:
            raise InputError(f"{first}: folder holds no image file ({', '.join(IMAGE_SUFFIXES)})")
        src = _images(files[:max_frames] if max_frames else files, min_size)
        src.description = f"{src.description} from {first}" + (f" ({len(labels)} label files left out)" if labels else "")
        return src
    for p in paths:
        if not p.exists():
            raise missing_input(p)
        if p.suffix.lower() not in IMAGE_SUFFIXES:
            raise InputError(
                f"{p}: not an image, video, bag, camera or stream (image suffixes: {', '.join(IMAGE_SUFFIXES)}; "
                f"videos: {', '.join(VIDEO_SUFFIXES)}; bags: .bag, .mcap, .db3 or a ROS 2 bag folder; "
                f"cameras: a device such as /dev/video0; streams: {', '.join(sc + '://' for sc in STREAM_SCHEMES)})"
            )
    return _images(paths[:max_frames] if max_frames else paths, min_size)
