"""What every command shares: the exit-code convention (stop signals and a
closed stdout included), console output (plain, ``--quiet``, ``--json``),
progress bars, the check of every output path before anything is written,
atomic video files and the background writer of per-frame outputs."""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import queue
import signal
import sys
import tempfile
import threading
import traceback
from pathlib import Path
from typing import Any, Callable, Dict, Generic, Iterable, Iterator, List, Optional, Tuple, TypeVar

import numpy as np

from .._messages import one_line
from ..io import PartFile
from ..report import jsonable

T = TypeVar("T")

#: Exit codes: done, an internal error, bad usage or input.
EXIT_OK, EXIT_INTERNAL, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """Bad usage or input: the command exits with code 2 and prints the
    message (which names the file or option) on one line."""


class Interrupted(BaseException):
    """A stop signal (SIGTERM, SIGHUP) as an exception in the main thread,
    so that the run unwinds as on Ctrl-C (a ``BaseException`` like
    ``KeyboardInterrupt``: no ``except Exception`` swallows it) and its
    clean-up removes the files it had not finished."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


class StdoutError(Exception):
    """Writing to stdout failed: the reader closed it (``BrokenPipeError``,
    as ``travrs ... --json | head -c 5``) or its device is full."""

    def __init__(self, error: OSError) -> None:
        super().__init__(error)
        self.error = error


#: The signals that stop a run as Ctrl-C does: process managers (systemd,
#: roslaunch) stop programs with SIGTERM; a closed terminal sends SIGHUP.
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

#: The exit code of a program that a closed pipe stopped (128 + SIGPIPE).
EXIT_BROKEN_PIPE = 128 + int(getattr(signal, "SIGPIPE", 13))


@contextlib.contextmanager
def stop_signals_raise() -> Iterator[None]:
    """While the block runs, the first of ``STOP_SIGNALS`` to arrive raises
    :class:`Interrupted` in the main thread; later ones are ignored, so that
    they cannot cut the clean-up short. A signal the process was started
    ignoring (``nohup`` ignores SIGHUP) stays ignored. The previous handlers are restored
    on leaving (``main`` is also called in-process). Off the main thread,
    where Python cannot set handlers, nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    raised: List[int] = []

    def handler(signum: int, frame: Any) -> None:
        if not raised:
            raised.append(signum)
            raise Interrupted(signum)

    previous: Dict[int, Any] = {}
    try:
        for sig in STOP_SIGNALS:
            if signal.getsignal(sig) is signal.SIG_IGN:
                continue  # ignored on purpose (nohup): the run must survive it, as before
            previous[sig] = signal.signal(sig, handler)
        yield
    finally:
        for sig, h in previous.items():
            # None: a handler set outside Python, which cannot be put back
            signal.signal(sig, h if h is not None else signal.SIG_DFL)


@contextlib.contextmanager
def signals_end_input(end: Callable[[str], None]) -> Iterator[None]:
    """While the block runs, the first Ctrl-C (SIGINT) or stop signal
    (``STOP_SIGNALS``) calls ``end(name)`` (``"SIGINT"``, ...) instead of
    interrupting: for a live input, which has no end of its own, it is the
    end, after which the run finishes its outputs as for any input. The
    handlers in force before are then put back, so that a second signal
    interrupts the run as usual (Ctrl-C twice: nothing is finished). A
    signal the process was started ignoring stays ignored; off the main
    thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: Dict[int, Any] = {}

    def restore() -> None:
        for sig, h in previous.items():
            signal.signal(sig, h if h is not None else signal.SIG_DFL)  # None: set outside Python
        previous.clear()

    def handler(signum: int, frame: Any) -> None:
        restore()
        end(signal.Signals(signum).name)

    try:
        for sig in (signal.SIGINT,) + STOP_SIGNALS:
            if signal.getsignal(sig) is signal.SIG_IGN:
                continue
            previous[sig] = signal.signal(sig, handler)
        yield
    finally:
        restore()


def stdout_failed(who: str, error: OSError) -> int:
    """The exit code, and the one line on stderr, when writing to stdout
    failed: a closed pipe stops the command quietly, as it stops Unix tools
    (exit 141 = 128 + SIGPIPE, nothing printed); any other error (a full
    device) is one line and exit 1, with no traceback (the cause is known).
    stdout is pointed at the null device first, so that Python's flush at
    exit does not print ``Exception ignored ... BrokenPipeError``."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # a stream without a descriptor (a test's capture)
        fd = None
    if fd is not None:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)
        os.close(devnull)
    if isinstance(error, BrokenPipeError):
        return EXIT_BROKEN_PIPE
    print(f"{who}: cannot write to stdout ({error.strerror or one_line(error)})", file=sys.stderr)
    return EXIT_INTERNAL


# The bindings' limit on worker threads (travrs.set_num_threads).
MAX_THREADS = 1024


def add_common_options(p: argparse.ArgumentParser, threads: bool = True) -> None:
    """``--quiet``, ``--json``, ``--debug`` and ``--threads`` on a subcommand.
    ``threads=False``: the command runs no Rust kernel, so ``--threads``
    would have no effect; it is left out of the help and refused by
    ``run_guarded`` with the reason (rather than argparse's bare
    "unrecognized arguments")."""
    g = p.add_argument_group("output and run options")
    g.add_argument("--quiet", "-q", action="store_true", help="no progress bar and no messages (errors still print)")
    g.add_argument("--json", action="store_true",
                   help="print one JSON document on stdout instead of tables (implies no progress bar)")
    g.add_argument("--debug", action="store_true", help="on an internal error, print the traceback")
    if threads:
        g.add_argument("--threads", type=int, default=0, metavar="N",
                       help="worker threads of the Rust kernels (default 0: one per core)")
    else:
        g.add_argument("--threads", type=int, default=None, dest="threads_without_effect", help=argparse.SUPPRESS)


class Console:
    """Console output of a command: human-readable text on stdout (silenced
    by ``--quiet``), or one JSON document at the end (``--json``); progress
    bars on stderr (tqdm) unless quiet, JSON, or stderr is not a terminal."""

    def __init__(self, quiet: bool = False, json_mode: bool = False) -> None:
        self.quiet = quiet
        self.json = json_mode

    def print(self, *parts: Any) -> None:
        if not (self.quiet or self.json):
            self._write(*parts)

    def emit_json(self, obj: Any) -> None:
        if self.json:
            self._write(json.dumps(jsonable(obj), indent=2, ensure_ascii=False))

    @staticmethod
    def _write(*parts: Any) -> None:
        try:
            print(*parts, flush=True)
        except OSError as e:  # a closed pipe, a full device: not the command's fault
            raise StdoutError(e) from None

    def progress(self, items: Iterable[T], total: Optional[int] = None, desc: str = "") -> Iterator[T]:
        if self.quiet or self.json or not sys.stderr.isatty():
            return iter(items)
        try:
            from tqdm import tqdm
        except ImportError:  # tqdm is a dependency, but a bar is only a nicety
            return iter(items)
        return iter(tqdm(items, total=total, desc=desc, unit="frame", leave=False, file=sys.stderr, dynamic_ncols=True))


def run_guarded(command: str, func: Callable[[argparse.Namespace, Console], int], args: argparse.Namespace) -> int:
    """Runs a command with the exit-code convention: 0 done; 2 bad usage or
    input (``UsageError``, ``travrs.sources.InputError``), a one-line
    message; 1 for an input too large for the memory available
    (``MemoryError``, one line: not a bug, so no traceback is saved) and
    for anything else, a short message and where the traceback went
    (``--debug`` prints it instead); 130 on Ctrl-C, and 128 + the signal on
    SIGTERM (143) or SIGHUP (129), after the same clean-up; 141 when the
    reader of stdout closed it, 1 and one line when stdout cannot be
    written otherwise (``stdout_failed``)."""
    from ..sources import InputError

    console = Console(getattr(args, "quiet", False), getattr(args, "json", False))
    threads = getattr(args, "threads", 0) or 0
    try:
        with stop_signals_raise():
            if getattr(args, "threads_without_effect", None) is not None:
                raise UsageError(f"--threads: has no effect with {command} (it sets the worker threads of the Rust "
                                 f"kernels, and {command} runs none)")
            if not 0 <= threads <= MAX_THREADS:
                raise UsageError(f"--threads: expected an integer in [0, {MAX_THREADS}], got {threads}")
            if threads:
                from .. import set_num_threads

                set_num_threads(threads)
            return int(func(args, console))
    except (UsageError, InputError) as e:
        # One line, whatever a library put in the message (a YAML parser's
        # report spans several).
        print(f"travrs {command}: {one_line(e)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"travrs {command}: interrupted", file=sys.stderr)
        return 130
    except Interrupted as e:
        print(f"travrs {command}: interrupted ({signal.Signals(e.signum).name})", file=sys.stderr)
        return 128 + e.signum
    except StdoutError as e:
        return stdout_failed(f"travrs {command}", e.error)
    except MemoryError as e:
        # The kernels name the buffer and its size; Python's own MemoryError may say nothing.
        print(f"travrs {command}: out of memory: {' '.join(str(e).split()) or 'an allocation failed'} (the frames are too large "
              "for the memory available: resize them, or free memory)", file=sys.stderr)
        return EXIT_INTERNAL
    except Exception as e:  # noqa: BLE001 - the top of the command: report, never a raw traceback
        if getattr(args, "debug", False):
            traceback.print_exc()
            print(f"travrs {command}: internal error: {type(e).__name__}: {e}", file=sys.stderr)
            return EXIT_INTERNAL
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        path = Path(tempfile.gettempdir()) / f"travrs-{command}-{stamp}-{os.getpid()}.log"
        try:
            path.write_text(traceback.format_exc())
            where = f"traceback in {path}"
        except OSError:
            where = "traceback not saved"
        print(f"travrs {command}: internal error: {type(e).__name__}: {e} ({where}; --debug prints it)",
              file=sys.stderr)
        return EXIT_INTERNAL


def check_recording(path: Optional[str], inputs: Iterable[Path] = ()) -> Optional[Path]:
    """The file of ``--rerun FILE.rrd`` (None without the option), checked
    before anything is written: rerun-sdk is installed, the file can be
    created (``check_outputs``). Nothing is created here: ``open_recording``
    makes the file, and any folder it needs, once the run starts writing.

    Raises:
        UsageError: rerun-sdk is not installed (the message says how to get
            it), or the file cannot be written.
    """
    if not path:
        return None
    from ..recording import _rerun

    try:
        _rerun()
    except ImportError as e:
        raise UsageError(f"--rerun: {e}") from None
    p = Path(path)
    if os.path.isdir(p):
        raise UsageError(f"--rerun: {p} is a folder; expected a file name such as run.rrd")
    if os.path.islink(p) and not os.path.exists(p):
        raise UsageError(f"--rerun: {p} is a symbolic link that leads nowhere (dangling or a loop)")
    check_outputs("--rerun", [p], inputs=inputs)
    return p


def open_recording(path: Optional[Path], application: str, clock: str = "relative") -> Any:
    """The rerun recording of a ``check_recording`` path (None for None);
    ``clock`` as in :class:`travrs.recording.RerunRecording`."""
    if path is None:
        return None
    from ..recording import RerunRecording

    return RerunRecording(path, application=application, clock=clock)


def open_server(address: Optional[str], title: str = "travrs") -> Any:
    """The :class:`travrs.mjpeg.MjpegServer` of ``--serve [HOST:]PORT``
    (None without the option), listening once this returns; ``HOST`` is
    127.0.0.1 when not given.

    Raises:
        UsageError: the address is not ``[HOST:]PORT`` or cannot be listened on.
    """
    if address is None:
        return None
    from ..mjpeg import MjpegServer

    host, sep, port = address.rpartition(":")
    host = host if sep else "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) <= 65535 or not host:
        raise UsageError(f"--serve: expected [HOST:]PORT with PORT in [0, 65535], such as 8080 or 0.0.0.0:8080, "
                         f"got {address!r}")
    try:
        return MjpegServer(host, int(port), title=title)
    except OSError as e:
        raise UsageError(f"--serve: cannot listen on {host}:{port} ({e.strerror or e})") from None


def _check_folder(option: str, d: Path) -> None:
    """Raises a ``UsageError`` naming ``option`` unless ``d`` is, or can be
    made, a folder this process can write in: ``d`` itself, or else its
    nearest existing ancestor, must be a writable folder (not a file, not a
    link that leads nowhere)."""
    q = d
    while not os.path.lexists(q) and q != q.parent:
        q = q.parent
    if os.path.islink(q) and not os.path.exists(q):
        raise UsageError(f"{option}: {q} is a symbolic link that leads nowhere (dangling or a loop)")
    if not os.path.isdir(q):
        raise UsageError(f"{option}: {d} exists and is not a folder" if q == d
                         else f"{option}: {q} is not a folder, so {d} cannot be created")
    if not os.access(q, os.W_OK | os.X_OK):
        raise UsageError(f"{option}: cannot write in {q} (permission denied or a read-only file system)")


def output_dir(path: Optional[str], default: str) -> Path:
    """The output folder (not created yet): ``path`` or ``default``. A usage
    error, before any work, when it exists and is not a folder or cannot be
    created or written, or given empty (``--out ""``, which used to mean the
    default)."""
    if path == "":
        raise UsageError(f"--out: expected a folder name, got '' (leave --out out for ./{default})")
    p = Path(path if path is not None else default)
    _check_folder("--out", p)  # names a link that leads nowhere, too
    return p


def check_outputs(option: str, files: Iterable[Path], folders: Iterable[Path] = (),
                  inputs: Iterable[Path] = ()) -> None:
    """Checks, before anything is written, every file a command will write
    (and ``folders``, those it writes in when it cannot name all their
    files yet), so that a run refused for its outputs writes nothing:

    * each folder is, or can be made, a folder this process can write in
      (not a file, not read-only);
    * no file's name is taken by a folder (a file cannot be renamed onto it);
    * no file is one of ``inputs`` (the same file, by device and inode: a
      link or another spelling of the path counts), which the run would
      overwrite with its output.

    Raises:
        UsageError: the first path that fails, named with ``option``.
    """
    by_folder: Dict[Path, List[Path]] = {d: [] for d in folders}
    for f in files:
        by_folder.setdefault(f.parent, []).append(f)
    ids = {}
    for q in inputs:
        try:
            st = os.stat(q)
        except OSError:
            continue
        ids[(st.st_dev, st.st_ino)] = q
    for d, fs in by_folder.items():
        _check_folder(option, d)
        if not fs or not os.path.isdir(d):
            continue  # a folder still to be made holds nothing
        with os.scandir(d) as it:
            there = {e.name: e for e in it}
        for f in fs:
            e = there.get(f.name)
            if e is None:
                continue
            if e.is_dir(follow_symlinks=False):  # a link is replaced by the rename, not followed
                raise UsageError(f"{option}: {f} is a folder, where this run writes a file")
            st = e.stat(follow_symlinks=False)
            if (st.st_dev, st.st_ino) in ids:
                raise UsageError(f"{option}: {f} is an input of this run and would be overwritten by its output; "
                                 f"choose another {option}")


class AtomicVideoWriter:
    """An OpenCV video written under a temporary name in its folder and
    renamed when closed without error (so an interrupted run leaves no
    half-written video). MP4 (``mp4v``) for ``.mp4``, Motion-JPEG for ``.avi``.

    Frames written with a ``stamp`` are placed on the video's clock, so that
    it plays in real time however irregularly they came: see :meth:`write`.
    """

    #: A gap between two stamped frames is filled by repeating the earlier
    #: frame for at most this many seconds; the rest of a longer gap (a
    #: stream that stalled, a bag recorded in two sessions) is cut out.
    MAX_HOLD_S = 10.0

    def __init__(self, path: Path, fps: float, size: Tuple[int, int]) -> None:
        import cv2

        self.path = Path(path)
        if not (np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps: expected a finite number > 0, got {fps!r}")
        self.fps = float(fps)
        self._part = PartFile(self.path, ".part" + self.path.suffix)
        try:  # a stop signal while OpenCV opens the file leaves no part behind either
            codec = "mp4v" if self.path.suffix.lower() == ".mp4" else "MJPG"
            fourcc = cv2.VideoWriter_fourcc(*codec)  # type: ignore[attr-defined]
            self.size = (int(size[0]), int(size[1]))
            self._w = cv2.VideoWriter(str(self._part.tmp), fourcc, self.fps, self.size)
            if not self._w.isOpened():
                raise RuntimeError(f"{self.path}: OpenCV cannot write this video format")
        except BaseException:
            self._part.finish(False)
            raise
        #: Frames in the video, repeats included.
        self.frames = 0
        #: Of those, repeats of an earlier frame that fill gaps between stamps.
        self.repeats = 0
        self._origin: Optional[float] = None  # the stamp of the video's first frame, moved on past cut gaps
        self._last: Optional[np.ndarray] = None

    def write(self, rgb: np.ndarray, stamp: Optional[float] = None) -> None:
        """Appends the frame ``rgb`` (resized to the video's size if need be).

        With ``stamp`` (seconds, on any origin), the frame belongs at
        ``round((stamp - first stamp) * fps)`` frames into the video: when
        that is later than the next frame, the frame before it is repeated
        until then, so that frames a live input dropped (or a bag's frames
        skipped for want of a pose) keep the video in real time instead of
        speeding it up. No frame is ever dropped: one that comes early (a
        faster rate than ``fps``) is written next. Gaps are filled for at
        most :attr:`MAX_HOLD_S` seconds; a stamp more than that before its
        place (the clock stepped back) is written next and the video's clock
        starts anew from it, so that later frames are placed again. Without a
        stamp (or with a non-finite one), the frame is simply written next.
        """
        import cv2

        img = rgb
        if (img.shape[1], img.shape[0]) != self.size:
            img = cv2.resize(img, self.size, interpolation=cv2.INTER_AREA)
        bgr = np.ascontiguousarray(img[:, :, ::-1])
        if stamp is not None and np.isfinite(stamp):
            if self._origin is None:
                self._origin = float(stamp) - self.frames / self.fps
            place = (float(stamp) - self._origin) * self.fps
            most = int(self.MAX_HOLD_S * self.fps)
            # The clock stepped back further than a hold (or jumped further
            # than a float counts frames, either way): it starts anew here.
            if not np.isfinite(place) or int(round(place)) - self.frames < -most:
                self._origin = float(stamp) - self.frames / self.fps
                place = float(self.frames)
            gap = int(round(place)) - self.frames
            hold = max(0, min(gap, most))
            if gap > hold:  # cut the rest of a long gap: later frames keep their places after it
                self._origin += (gap - hold) / self.fps
            if self._last is not None:
                for _ in range(hold):
                    self._w.write(self._last)
                self.frames += hold
                self.repeats += hold
        self._w.write(bgr)
        self.frames += 1
        self._last = bgr

    def close(self, ok: bool = True) -> None:
        """Finishes the video and renames it into place (``ok``), or deletes it."""
        self._part.finish(ok, self._w.release)

    def __enter__(self) -> "AtomicVideoWriter":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close(exc_type is None)


class BackgroundWriter(Generic[T]):
    """Calls ``write(item)`` for every item put, in the order put, on one
    background thread, so that a frame's outputs are encoded and written
    while the next frame is segmented (the kernels and OpenCV's encoders
    release the GIL, so the two overlap on a machine with a core to spare).

    At most ``depth`` items wait; ``put`` blocks beyond that, so memory
    stays bounded when writing is the slower side. The first exception
    raised by ``write`` stops the writing: the items after it are dropped,
    and the next ``put``, or ``close``, raises that exception in the
    caller's thread.
    """

    _STOP = object()

    def __init__(self, write: Callable[[T], None], depth: int = 4) -> None:
        if depth < 1:
            raise ValueError(f"depth: expected an integer >= 1, got {depth!r}")
        self._write = write
        self._queue: "queue.Queue[Any]" = queue.Queue(maxsize=depth)
        self._error: Optional[BaseException] = None
        self._closed = False
        self._stop_sent = False
        self._abort = False
        # Set when the thread has returned. Waited on rather than the thread
        # joined: a join cut short by Ctrl-C marks the thread stopped though
        # it runs on (CPython 3.11), and a second join then returns at once.
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="travrs-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while True:
                item = self._queue.get()
                if item is self._STOP:
                    return
                if self._error is None and not self._abort:
                    try:
                        self._write(item)
                    except BaseException as e:  # handed to the caller's thread
                        self._error = e
        finally:
            self._done.set()

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error

    def put(self, item: T) -> None:
        """Queues ``item``; raises the writer's exception if it has stopped."""
        if self._closed:
            raise RuntimeError("BackgroundWriter.put: the writer is closed")
        self._raise()
        self._queue.put(item)

    def _stop(self) -> None:
        self._closed = True
        if not self._stop_sent:  # not sent yet, or its put was cut short
            self._queue.put(self._STOP)
            self._stop_sent = True

    def close(self) -> None:
        """Writes every queued item, stops the thread, and raises the
        writer's exception if there was one. Safe to call twice, and again
        after a call cut short (Ctrl-C while it waited): it waits again."""
        self._stop()
        self._done.wait()
        self._raise()

    def abort(self) -> None:
        """Drops the items not yet begun and waits for the one being written,
        so that nothing writes any more once this returns (the run's files
        can then be closed); raises nothing of the writer's."""
        self._abort = True
        self._stop()
        self._done.wait()
