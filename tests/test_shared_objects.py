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

import copy
import pickle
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


# ---------------------------------------------------------------- TARTS


def _prototype_segmenter(reference):
    return travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(), reference, n_segments=200)


def test_one_prototype_segmenter_segments_from_several_threads():
    """Regression guard (passed before): segment keeps no state."""
    frames = [textured(600 + s, *LARGE) for s in range(WORKERS)]
    seg = _prototype_segmenter(frames[0][-64:, 200:300].copy())
    want = [seg.segment(f) for f in frames]
    got = run_threads([lambda f=f: seg.segment(f) for f in frames * 2])
    for i, g in enumerate(got):
        assert_same(g, want[i % len(frames)], f"frame {i % len(frames)}")


def test_concurrent_prototype_updates_are_none_lost():
    """The same EMA step from several threads: the order does not matter,
    so the prototype must be the sequential one. Before, each update read
    the prototype, computed, and wrote it back, and concurrent updates
    overwrote one another (every run here lost some)."""
    p0 = np.ones(16, np.float32)
    f = np.arange(16, dtype=np.float64)
    n, threads = 400, 4
    want = _prototype_segmenter(p0.copy())
    for _ in range(n * threads):
        want.update(f, 0.999)
    seg = _prototype_segmenter(p0.copy())
    run_threads([lambda: [seg.update(f, 0.999) for _ in range(n)]] * threads, workers=threads)
    assert_same(seg.prototype, want.prototype, "prototype")


def test_segment_while_the_prototype_is_updated():
    """Each frame is segmented with the prototype before or after an
    update, never a mixture: each result is one of the sequential ones."""
    frame = textured(700, *LARGE)
    feats = travrs.HandcraftedBackbone()(frame)
    f_new = feats[5:10, 5:10].reshape(-1, feats.shape[2]).mean(axis=0)
    seg = _prototype_segmenter(frame[-64:, 200:300].copy())
    ref = _prototype_segmenter(seg.prototype)
    states = [ref.segment(frame).similarity]
    for _ in range(6):
        ref.update(f_new, 0.5)
        states.append(ref.segment(frame).similarity)

    def updater():
        for _ in range(6):
            seg.update(f_new, 0.5)

    got = run_threads([updater] + [lambda: seg.segment(frame)] * 8)
    for r in got[1:]:
        assert any(np.array_equal(r.similarity, s) for s in states), "a result of no prototype the segmenter held"
    assert_same(seg.prototype, ref.prototype, "prototype")


def test_a_prototype_segmenter_still_pickles_and_copies():
    """Regression guard: the lock that serialises updates is left out of a
    pickle or a copy, which gets a fresh one (it pickled before the lock)."""
    seg = _prototype_segmenter(np.ones(8, np.float32))
    for other in (pickle.loads(pickle.dumps(seg)), copy.deepcopy(seg)):
        other.update(np.arange(8.0), 0.5)
        assert_same(seg.prototype, np.ones(8, np.float32))
        assert not np.array_equal(other.prototype, seg.prototype)


# ------------------------------------------------- trajectory memory


class PausingNumpy:
    """``numpy`` for ``travrs.trajectory``, except that one function pauses
    the calls of one thread until told to go on: a race between threads made
    to happen at a chosen point, every time."""

    def __init__(self, name: str, thread: threading.Thread | None = None):
        self.name, self.thread = name, thread
        self.entered, self.resume = threading.Event(), threading.Event()

    def __getattr__(self, attr):
        fn = getattr(np, attr)
        if attr != self.name:
            return fn

        def paused(*args, **kwargs):
            if threading.current_thread() is self.thread and not self.resume.is_set():
                self.entered.set()
                assert self.resume.wait(TIMEOUT), "never resumed"
            return fn(*args, **kwargs)

        return paused


def _memory_and_camera():
    cam = travrs.Camera(np.array([[200.0, 0, 159.5], [0, 200.0, 119.5], [0, 0, 1]]), 320, 240)
    mount = travrs.forward_camera_mount(0.8, 0.35)
    feats = np.ones((15, 20, 4), np.float32)

    def add(mem, x, **kw):
        pose = np.array([x, 0.0, 0.0])
        return mem.add(pose, travrs.world_from_base(pose) @ mount, cam, feats, **kw)

    return add


def _in_thread(fn):
    out = {}

    def run():
        try:
            out["value"] = fn()
        except BaseException as e:  # reported by the test
            out["error"] = e

    t = threading.Thread(target=run, daemon=True)
    return t, out


def test_a_node_added_while_a_view_is_chosen_is_seen_next_time(monkeypatch):
    """``select_viewpoint`` keeps the nodes' stacked transforms between
    calls. Before, a node added while the stack was being built was left out
    of it for good: the stale stack was stored after the add had cleared
    it, and every later choice ignored the new node."""
    add = _memory_and_camera()
    mem = travrs.TrajectoryMemory(max_nodes=50, spacing=0.1)
    for i in range(5):
        add(mem, 0.5 * i)
    path = np.array([[3.0, 0.0, 0.0], [3.4, 0.0, 0.0]])
    t, out = _in_thread(lambda: mem.select_viewpoint(path, 0.5, older_than=10**9, rho=0.0))
    numpy = PausingNumpy("stack", t)
    monkeypatch.setattr(trajectory, "np", numpy)
    t.start()
    assert numpy.entered.wait(TIMEOUT)
    add(mem, 2.6)  # nearer the path than any other node
    numpy.resume.set()
    t.join(TIMEOUT)
    assert not t.is_alive() and "error" not in out, out
    sel = mem.select_viewpoint(path, 0.5, older_than=10**9, rho=0.0)
    assert sel is not None and sel.node.index == 5, "the new node was left out of the choice"


def test_two_adds_at_once_keep_the_spacing_and_the_indices(monkeypatch):
    """Two threads adding nodes at nearly the same pose: only the first is
    stored (the spacing holds as for two adds in a row), and indices stay
    unique. Before, both passed the spacing test before either was stored."""
    add = _memory_and_camera()
    mem = travrs.TrajectoryMemory(max_nodes=50, spacing=0.1)
    add(mem, 0.0)
    t, out = _in_thread(lambda: add(mem, 0.5))
    numpy = PausingNumpy("ascontiguousarray", t)
    monkeypatch.setattr(trajectory, "np", numpy)
    t.start()
    assert numpy.entered.wait(TIMEOUT)
    assert add(mem, 0.52) is True
    numpy.resume.set()
    t.join(TIMEOUT)
    assert not t.is_alive() and "error" not in out, out
    assert out["value"] is False, "a node within spacing of another was stored"
    assert [n.index for n in mem] == [0, 1] and mem.next_index == 2


def test_many_adds_and_choices_at_once():
    """Regression guard: adds from several threads and choices between them
    leave unique, consecutive indices and a choice that sees every node."""
    add = _memory_and_camera()
    mem = travrs.TrajectoryMemory(max_nodes=10_000, spacing=0.0)
    n = 150
    path = np.array([[1000.0, 0.0, 0.0], [1000.4, 0.0, 0.0]])

    def adder(k):
        for i in range(n):
            add(mem, 0.01 * (k * n + i), force=True)

    def chooser():
        for _ in range(n):
            mem.select_viewpoint(path, 0.5, older_than=10**9, rho=0.0)

    run_threads([lambda k=k: adder(k) for k in range(3)] + [chooser], workers=4)
    assert sorted(nd.index for nd in mem) == list(range(3 * n)) and mem.next_index == 3 * n
    far = np.array([[100.0, 0.0, 0.0], [100.4, 0.0, 0.0]])
    sel = mem.select_viewpoint(far, 0.5, older_than=10**9, rho=0.0)
    assert sel is None or sel.node.pose[0] == max(nd.pose[0] for nd in mem)


def test_reading_the_memory_while_nodes_are_added():
    """``nbytes`` and ``latest`` while another thread adds nodes to a full
    memory. Before, ``nbytes`` iterated the deque itself and failed with
    "RuntimeError: deque mutated during iteration" when an add came in
    between."""
    add = _memory_and_camera()
    mem = travrs.TrajectoryMemory(max_nodes=30, spacing=0.0)
    done = threading.Event()

    def adder():
        try:
            for i in range(2000):
                add(mem, 0.01 * i, force=True)
        finally:
            done.set()

    def reader():
        reads = 0
        while not done.is_set():
            assert mem.nbytes >= 0
            latest = mem.latest
            assert latest is None or latest.index < mem.next_index
            reads += 1
        return reads

    run_threads([adder, reader, reader], workers=3)
    assert len(mem) == 30 and mem.next_index == 2000


def test_a_memory_still_pickles():
    """Regression guard: the lock is left out of a pickle (it pickled before)."""
    add = _memory_and_camera()
    mem = travrs.TrajectoryMemory(max_nodes=5, spacing=0.1)
    add(mem, 0.0)
    back = pickle.loads(pickle.dumps(mem))
    assert add(back, 0.5) and [n.index for n in back] == [0, 1] and len(mem) == 1


# -------------------------------------------------------------- adapter


class BlockingSegmenter:
    """A segmenter whose first ``segment`` call waits until released; it
    records how many calls run at once."""

    def __init__(self, dim=4):
        self.release, self.entered = threading.Event(), threading.Event()
        self.lock = threading.Lock()
        self.running = self.most = self.calls = 0
        self.dim = dim

    def segment(self, image):
        with self.lock:
            self.calls += 1
            first = self.calls == 1
            self.running += 1
            self.most = max(self.most, self.running)
        try:
            if first:
                self.entered.set()
                assert self.release.wait(TIMEOUT), "never released"
            h, w = image.shape[:2]

            class R:
                features = np.ones((h // 16, w // 16, self.dim), np.float32)

            return R()
        finally:
            with self.lock:
                self.running -= 1

    def update(self, feature, momentum):
        return 0.0

    @property
    def prototype(self):
        return np.ones(self.dim, np.float32)


def test_adapter_steps_from_two_threads_run_one_after_the_other():
    """A second ``step`` while one is running waits for it: the frames are
    stored in the order their steps began, and the log counts them in that
    order. Before, the second ran through while the first was segmenting,
    so the second frame's pose came first in the footprint path and the
    memory."""
    cam = travrs.Camera(np.array([[200.0, 0, 159.5], [0, 200.0, 119.5], [0, 0, 1]]), 320, 240)
    seg = BlockingSegmenter()
    adapter = travrs.OnlineAdapter(seg, travrs.forward_camera_mount(0.8, 0.35), 0.5, 0.0, camera=cam, spacing=0.0)
    image = np.zeros((240, 320, 3), np.uint8)
    a, out_a = _in_thread(lambda: adapter.step(image, (0.0, 0.0, 0.0), stamp=1.0))
    b, out_b = _in_thread(lambda: adapter.step(image, (0.2, 0.0, 0.0), stamp=2.0))
    a.start()
    assert seg.entered.wait(TIMEOUT)
    b.start()
    b.join(0.5)  # long enough for b to run through, as it did before
    seg.release.set()
    a.join(TIMEOUT)
    b.join(TIMEOUT)
    assert not a.is_alive() and not b.is_alive()
    assert "error" not in out_a and "error" not in out_b, (out_a, out_b)
    assert seg.most == 1, "two steps segmented at once"
    assert [n.timestamp for n in adapter.memory] == [1.0, 2.0]
    assert adapter.steps == 2


def test_adapter_from_several_threads_keeps_a_consistent_state():
    """Regression guard with the real segmenter: steps from several threads
    at once all return and leave one memory node and one step per frame."""
    seq = travrs.synth.default_sequence(n_frames=8, width=160, height=120)
    frames = list(seq)
    seg = _prototype_segmenter(seq.reference_image())
    adapter = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.5, 0.0, camera=seq.camera, spacing=0.0, update_every=0.2)
    run_threads([lambda f=f: adapter.step(f.image, f.pose, stamp=f.stamp) for f in frames], workers=4)
    assert adapter.steps == len(frames)
    assert sorted(n.timestamp for n in adapter.memory) == [f.stamp for f in frames]
    assert sorted(u.step for u in adapter.updates) == sorted({u.step for u in adapter.updates})


def test_an_adapter_still_pickles():
    """Regression guard: the lock is left out of a pickle (it pickled before)."""
    seq = travrs.synth.default_sequence(n_frames=2, width=64, height=48)
    adapter = travrs.OnlineAdapter(_prototype_segmenter(np.ones(8, np.float32)), seq.T_base_camera, 0.5, 0.0,
                                   camera=seq.camera)
    back = pickle.loads(pickle.dumps(adapter))
    back.reset_path()
    assert back.steps == 0 and back.width == adapter.width
