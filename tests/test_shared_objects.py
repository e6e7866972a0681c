"""One object used from several Python threads at once (one segmenter
shared by a thread pool, a ROS 2 callback and a timer on the same adapter).

Each class with state is safe to share: every call runs whole, as if it
were alone, and calls from several threads are serialised; where a result
depends on the order of calls (video mode, the adapter, the trajectory
memory) the order is that in which the threads get there. Calls that keep
no state (``PrototypeSegmenter.segment``) run in parallel. Before, two
``segment`` calls on one ``GenerativeSegmenter`` raised pyo3's bare
``RuntimeError: Already borrowed``, concurrent ``PrototypeSegmenter.update``
calls lost updates, and the adapter and the memory interleaved their state.
"""

from __future__ import annotations

import random
import threading

import numpy as np
import pytest

import travrs
from travrs import _core, trajectory
from thread_helpers import TIMEOUT, WORKERS, assert_same, run_threads, textured

LARGE = (480, 640)


# ----------------------------------------------------------- generative


@pytest.mark.parametrize("superpixels", ["felzenszwalb", "slic"])
def test_one_generative_segmenter_from_several_threads(superpixels):
    """Not in video mode each frame's result is independent of the others:
    from several threads at once they are exactly the sequential ones."""
    seg = travrs.GenerativeSegmenter(superpixels=superpixels)
    frames = [textured(200 + s, *LARGE) for s in range(WORKERS)]
    want = [seg.segment(f) for f in frames]
    order = list(range(len(frames))) * 2
    random.Random(2).shuffle(order)
    got = run_threads([lambda i=i: seg.segment(frames[i]) for i in order])
    for i, g in zip(order, got):
        assert_same(g, want[i], f"frame {i}")


def test_one_generative_segmenter_from_two_sequences():
    seg = travrs.GenerativeSegmenter()
    streams = [[textured(300 + 10 * s + i, *LARGE) for i in range(3)] for s in range(3)]
    want = [[seg.segment(f) for f in frames] for frames in streams]
    got = run_threads([lambda fr=fr: list(seg.segment_sequence(fr, batch_size=2)) for fr in streams])
    for s, (g, w) in enumerate(zip(got, want)):
        for i, (a, b) in enumerate(zip(g, w)):
            assert_same(a, b, f"stream {s} frame {i}")


def test_generative_state_and_reset_while_frames_run():
    """The video mode's carried state read, set and reset while other
    threads run frames on the same segmenter: every call returns, and each
    frame's result is one that a sequential order of the calls gives."""
    seg = travrs.GenerativeSegmenter(temporal=True)
    frame = textured(400, *LARGE)
    first = travrs.GenerativeSegmenter(temporal=True).segment(frame)  # from no carried state

    def reader():
        s = seg.state
        assert s is None or set(s) == {"rates", "g_max", "lambda"}
        return s

    calls = [lambda: seg.segment(frame)] * 4 + [reader] * 4 + [seg.reset] * 2
    random.Random(3).shuffle(calls)
    for r in run_threads(calls):
        if isinstance(r, travrs.GenerativeResult) and r.params["iterations"] > 1:
            assert_same(r, first)  # a full fit: from no carried state
    assert seg.state is None or np.isfinite(seg.state["lambda"])


def test_one_generative_pipeline_run_and_run_batch_together():
    """``_core.GenerativePipeline`` itself: ``run`` and ``run_batch`` from
    several threads at once give the sequential results."""
    pipe = _core.GenerativePipeline()
    frames = [textured(500 + s, *LARGE) for s in range(4)]
    want = [pipe.run(f) for f in frames]
    calls = [lambda f=f: pipe.run(f) for f in frames] + [lambda: pipe.run_batch(frames)]
    got = run_threads(calls)
    for i, g in enumerate(got[:4]):
        assert_same(g, want[i], f"run {i}")
    for i, g in enumerate(got[4]):
        assert_same(g, want[i], f"run_batch frame {i}")
