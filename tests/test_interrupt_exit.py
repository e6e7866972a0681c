"""Ctrl-C (SIGINT, a KeyboardInterrupt in the main thread) while worker
threads are inside kernels, then interpreter exit: the process must end,
with the KeyboardInterrupt, and not hang in the threads' Rust code, the
kept segmenters, the buffer pool, the rayon pool or a shared object's lock.

Each case runs in a fresh interpreter with a 60 s timeout. The workers do a
bounded number of calls, so an exit that waits for them (ThreadPoolExecutor
joins its threads at exit) ends; daemon threads are cut off while they may
be inside a kernel. Regression guards: they passed before the locks, and
they check that the locks added no hang.

The daemon case also crashed: on Python < 3.14 a daemon thread that comes
out of a kernel after finalization has begun is ended by ``pthread_exit``,
whose forced unwinding through the Rust frames segfaulted in about one run
in thirty (2 of 60 runs on CPython 3.11, with the newest and the oldest
supported dependencies). Such a thread now parks before it asks for the GIL
(``crates/trav-py/src/detach.rs``): 0 of 60 runs crashed. The case is
repeated twelve times below, so that a regression shows in about one suite
run in three.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(os.name != "posix", reason="sends SIGINT to the child")

TIMEOUT = 60

SCRIPT = textwrap.dedent(
    """
    import os, signal, sys, threading, time
    from concurrent.futures import ThreadPoolExecutor
    import numpy as np
    import travrs

    mode, calls = sys.argv[1], int(sys.argv[2])
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8) for _ in range(4)]
    shared = travrs.GenerativeSegmenter()  # one segmenter for all: its lock is contended
    tarts = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(), images[0][-64:, :64].copy())
    inside = threading.Barrier(5)

    def work(i):
        im = images[i]
        inside.wait()
        for n in range(calls):
            travrs.felzenszwalb(im, grey=n % 2 == 1)
            travrs.slic(im, 300)
            shared.segment(im)
            tarts.update(tarts.segment(im).features.mean(axis=(0, 1)), 0.9)
            if n % 3 == 0:
                travrs.set_num_threads(1 + n % 2)

    def interrupt():
        inside.wait()
        time.sleep(0.05)  # the workers are in their first calls
        os.kill(os.getpid(), signal.SIGINT)

    threading.Thread(target=interrupt, daemon=True).start()
    if mode == "executor":
        pool = ThreadPoolExecutor(4)
        futures = [pool.submit(work, i) for i in range(4)]
        for f in futures:
            f.result()
    else:
        for i in range(4):
            threading.Thread(target=work, args=(i,), daemon=True).start()
        while True:
            time.sleep(0.01)
    print("not interrupted")
    """
)


@pytest.mark.parametrize("mode, calls", [("executor", 2)] + [("daemon", 10_000)] * 12)
def test_ctrl_c_while_threads_are_in_kernels_exits(tmp_path, mode, calls):
    script = tmp_path / "interrupted.py"
    script.write_text(SCRIPT)
    try:
        proc = subprocess.run([sys.executable, str(script), mode, str(calls)], capture_output=True, text=True,
                              timeout=TIMEOUT, env=dict(os.environ))
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"the interpreter did not exit within {TIMEOUT} s after Ctrl-C ({mode}): {e.stderr!r}")
    assert "not interrupted" not in proc.stdout, "the signal came after the work: the test did not test"
    # Python ends an uncaught KeyboardInterrupt by the signal itself.
    assert proc.returncode == -signal.SIGINT, (proc.returncode, proc.stderr[-2000:])
    assert proc.stderr.rstrip().endswith("KeyboardInterrupt"), proc.stderr[-2000:]


WINDOW_SCRIPT = textwrap.dedent(
    """
    import threading, time
    import numpy as np
    import travrs

    img = np.random.default_rng(0).integers(0, 256, (2000, 3000, 3), dtype=np.uint8)
    started = threading.Event()

    def work():
        started.set()
        while True:
            travrs.felzenszwalb(img)

    class SlowExit:
        # Deleted while the modules are torn down, after finalization has
        # begun: the worker's kernel ends meanwhile, and it must not re-enter.
        def __del__(self):
            time.sleep(2)

    threading.Thread(target=work, daemon=True).start()
    started.wait()
    time.sleep(0.1)
    slow = SlowExit()
    print("exiting", flush=True)
    """
)


def test_a_daemon_thread_whose_kernel_ends_during_finalization_does_not_stop_the_exit(tmp_path):
    """The kernel ends while the main thread is still finalizing (a module
    global's ``__del__`` sleeps): the thread parks, and the process exits
    normally, neither hung nor crashed."""
    script = tmp_path / "window.py"
    script.write_text(WINDOW_SCRIPT)
    try:
        proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=TIMEOUT)
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"the interpreter did not exit within {TIMEOUT} s: {e.stderr!r}")
    assert proc.returncode == 0 and proc.stdout.strip() == "exiting", (proc.returncode, proc.stderr[-2000:])

