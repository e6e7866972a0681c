"""Kernels called from several Python threads at once (a ROS 2 node with a
multi-threaded executor, one thread per camera, a thread pool over a folder
of images): they release the GIL, so the calls really run together in Rust
and share its process-wide state (the kept Felzenszwalb segmenters, the
buffer pool, the rayon pool). Each thread gets its own images, and every
result must be exactly what the same call gives alone; also while another
thread keeps changing ``travrs.set_num_threads``."""

from __future__ import annotations

import itertools
import random
import threading

import numpy as np
import pytest

import travrs
from travrs import _core, synth
from thread_helpers import TIMEOUT, WORKERS, assert_same, run_threads, textured

# Sizes that take each path: below the sequential threshold (64 Ki pixels),
# above it and above Felzenszwalb's parallel threshold (128 Ki), and above
# the largest image Felzenszwalb keeps a segmenter for (1 Mi pixels).
SMALL, LARGE, HUGE = (120, 160), (480, 640), (1030, 1040)


def check_concurrent(fn, inputs, repeats=2, seed=0):
    """``fn(*args)`` for every ``args`` of ``inputs`` in turn, then all of
    them again ``repeats`` times over, shuffled, from ``WORKERS`` threads at
    once: each concurrent result must equal its sequential one."""
    want = [fn(*args) for args in inputs]
    order = [i for i in range(len(inputs)) for _ in range(repeats)]
    random.Random(seed).shuffle(order)
    got = run_threads([lambda i=i: fn(*inputs[i]) for i in order])
    for i, g in zip(order, got):
        assert_same(g, want[i], f"{fn.__name__ if hasattr(fn, '__name__') else fn}(input {i})")


# ------------------------------------------------------------- superpixels


@pytest.mark.parametrize("shape", [SMALL, LARGE], ids=["small", "large"])
@pytest.mark.parametrize("distance", ["euclidean", "manhattan"])
def test_slic(shape, distance):
    inputs = [(textured(s, *shape), n) for s, n in zip(range(6), [50, 400, 120, 400, 900, 200])]
    check_concurrent(lambda im, n: travrs.slic(im, n, distance=distance), inputs)


def test_slic_with_a_mask():
    inputs = []
    for s in range(4):
        im = textured(10 + s, *LARGE)
        mask = np.zeros(LARGE, bool)
        mask[40 * s:, 10:600 - 30 * s] = True
        inputs.append((im, mask))
    check_concurrent(lambda im, m: travrs.slic(im, 200, mask=m), inputs)


@pytest.mark.parametrize("shape", [SMALL, LARGE], ids=["small", "large"])
def test_felzenszwalb_kept_segmenters(shape):
    """Colour and grey, RGB and (H, W) images, and parameters that differ
    from call to call: the kept segmenters are handed from call to call
    with new parameters and sizes."""
    inputs = []
    for s in range(8):
        h, w = shape[0] - 8 * (s % 3), shape[1] - 4 * s  # sizes differ too
        grey_image = s % 4 == 3
        im = textured(20 + s, h, w, grey=grey_image)
        inputs.append((im, [0.5, 0.0, 0.8, 1.5][s % 4], [100.0, 300.0, 50.0][s % 3], [100, 20, 0, 1][s % 4], s % 2 == 1))
    check_concurrent(lambda im, sigma, k, m, grey: travrs.felzenszwalb(im, sigma, k, m, grey), inputs, repeats=3)


def test_felzenszwalb_uncached_and_cached_together():
    """Images above the kept segmenters' size (each call its own buffers)
    mixed with ones below it."""
    inputs = [(textured(30, *HUGE), False), (textured(31, *HUGE), True),
              (textured(32, *LARGE), False), (textured(33, *SMALL), True)]
    check_concurrent(lambda im, grey: travrs.felzenszwalb(im, grey=grey), inputs, repeats=2)


# ---------------------------------------------------- descriptors and cues


def _labels(im):
    return travrs.felzenszwalb(im)


def _window(im):
    return travrs.paper_safe_window(*im.shape[:2])


@pytest.mark.parametrize("shape", [SMALL, LARGE], ids=["small", "large"])
def test_descriptor_and_cue_kernels(shape):
    images = [textured(40 + s, *shape) for s in range(5)]
    labels = [_labels(im) for im in images]
    check_concurrent(travrs.descriptor_bins, [(im,) for im in images])
    check_concurrent(lambda im, lab: travrs.superpixel_histograms(im, lab, _window(im)), list(zip(images, labels)))
    check_concurrent(lambda im, lab: travrs.traversability_cues(im, lab, _window(im)), list(zip(images, labels)))
    hists = [travrs.superpixel_histograms(im, lab) for im, lab in zip(images, labels)]
    pairs = [(h["superpixels"][c], h["window"][c]) for h in hists for c in ("hue", "lbp")]
    check_concurrent(travrs.g_statistic, pairs)


def test_generative_model_kernels():
    images = [textured(50 + s, *SMALL) for s in range(5)]
    labels = [_labels(im) for im in images]
    fits = []
    for im, lab in zip(images, labels):
        h = travrs.superpixel_histograms(im, lab, _window(im))
        cues = travrs.traversability_cues(im, lab, _window(im))
        fits.append((cues, h["sizes"], h["rows"], im.shape[0]))
    check_concurrent(lambda c, s, r, H: travrs.fit_generative_model(c, s, r, H), fits)
    models = [travrs.fit_generative_model(*f) for f in fits]
    check_concurrent(
        lambda f, m: travrs.generative_log_ratio(f[0], m["rates"], m["g_max"], f[2], f[3], m["lambda"]),
        list(zip(fits, models)))
    check_concurrent(lambda lab, v: travrs.paint_superpixels(lab, v),
                     [(lab, np.arange(lab.max() + 1, dtype=float) * (s + 1)) for s, lab in enumerate(labels)])


# ------------------------------------------------------------------ TARTS


@pytest.mark.parametrize("shape", [SMALL, LARGE], ids=["small", "large"])
def test_prototype_kernels(shape):
    images = [textured(60 + s, *shape) for s in range(5)]
    grid = (shape[0] // 16, shape[1] // 16)
    feats = [_core.handcrafted_features(im, *grid) for im in images]
    protos = _core.reference_prototypes([f[-3:] for f in feats], 1)
    check_concurrent(lambda im: _core.handcrafted_features(im, *grid), [(im,) for im in images])
    check_concurrent(lambda im, f: _core.segment_frame(im, f, protos, 300), list(zip(images, feats)))
    labels = [travrs.slic(im, 300) for im in images]
    check_concurrent(lambda lab, f: _core.match_superpixels(lab, f, protos, "bilinear"), list(zip(labels, feats)))
    check_concurrent(lambda lab, f: _core.superpixel_features(lab, f), list(zip(labels, feats)))
    check_concurrent(lambda *fs: _core.reference_prototypes(list(fs), 3), [tuple(feats[i:i + 3]) for i in range(3)])


def test_segmenters_one_per_thread():
    """A GenerativeSegmenter (fused Felzenszwalb, SLIC, video mode, and
    ``segment_sequence``) and a PrototypeSegmenter with the handcrafted
    backbone per thread, each over its own frames."""
    def runs(s):
        frames = [textured(100 * s + i, *(SMALL if s % 2 else LARGE)) for i in range(3)]
        kind = s % 5
        if kind == 0:
            seg = travrs.GenerativeSegmenter()
            return lambda: [seg.segment(f) for f in frames]
        if kind == 1:
            seg = travrs.GenerativeSegmenter(temporal=True, grey=True)
            return lambda: [seg.segment(f) for f in frames]
        if kind == 2:
            seg = travrs.GenerativeSegmenter(superpixels="slic", n_segments=150)
            return lambda: [seg.segment(f) for f in frames]
        if kind == 3:
            seg = travrs.GenerativeSegmenter(temporal=True)
            return lambda: list(seg.segment_sequence(frames, batch_size=2))
        seg = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(), frames[0][-48:, :64].copy(), n_segments=200)
        return lambda: [seg.segment(f) for f in frames]

    # Sequential: each thread's segmenter made afresh, so both start alike.
    want = [runs(s)() for s in range(2 * WORKERS)]
    got = run_threads([runs(s) for s in range(2 * WORKERS)])
    for s, (g, w) in enumerate(zip(got, want)):
        assert_same(g, w, f"thread {s}")


# -------------------------------------------------------------- footprint


def test_footprint_kernels():
    seq = synth.default_sequence(n_frames=40, width=320, height=240)
    cam = seq.camera
    cases = [(seq.T_world_camera(i), seq.poses[i + 3:i + 12], 0.4 + 0.05 * (i % 4)) for i in range(0, 24, 3)]
    check_concurrent(lambda T, path, w: travrs.project_footprint(cam, T, path, w, 0.3), cases)
    check_concurrent(lambda T, path, w: travrs.visible_fraction(cam, T, path, w), cases)
    Ts = np.stack([seq.T_world_camera(i) for i in range(30)])
    check_concurrent(
        lambda path, i: _core.select_viewpoint([cam] * 30, Ts, list(range(30)), path, 0.5, older_than=i, rho=0.5),
        [(seq.poses[i:i + 6], i) for i in range(6, 30, 4)])
    masks = [travrs.project_footprint(cam, T, path, w)[0] for T, path, w in cases]
    check_concurrent(lambda m: travrs.patch_mask(m, (15, 20)), [(m,) for m in masks])
    check_concurrent(lambda m: travrs.patch_coverage(m, (15, 20)), [(m,) for m in masks])
    feats = _core.handcrafted_features(textured(70, 240, 320), 15, 20)
    check_concurrent(lambda m: travrs.masked_mean(feats, travrs.patch_mask(m, (15, 20))), [(m,) for m in masks])


# ------------------------------------------------------ set_num_threads


@pytest.fixture
def default_threads():
    yield
    travrs.set_num_threads(0)


def test_set_num_threads_while_other_threads_compute(default_threads):
    """One thread keeps swapping the pool (1, 2, 3 threads and the default)
    while the others run kernels of every size: no crash, no hang, and the
    same results."""
    images = [textured(80 + s, *shape) for s, shape in enumerate([SMALL, LARGE] * 3)]
    grid = lambda im: (im.shape[0] // 16, im.shape[1] // 16)  # noqa: E731
    work = [
        lambda im: travrs.slic(im, 200),
        lambda im: travrs.felzenszwalb(im),
        lambda im: travrs.felzenszwalb(im, grey=True, k=300.0),
        lambda im: travrs.traversability_cues(im, travrs.felzenszwalb(im), _window(im)),
        lambda im: _core.handcrafted_features(im, *grid(im)),
        lambda im: travrs.GenerativeSegmenter().segment(im),
        lambda im: list(travrs.GenerativeSegmenter().segment_sequence([im, im[::-1].copy()])),
    ]
    cases = list(itertools.product(range(len(work)), range(len(images))))
    want = {c: work[c[0]](images[c[1]]) for c in cases}

    stop = threading.Event()
    swaps = [0]

    def swapper():
        for n in itertools.cycle([1, 2, 3, 0]):
            if stop.is_set():
                return
            travrs.set_num_threads(n)
            assert travrs.get_num_threads() >= 1
            swaps[0] += 1

    t = threading.Thread(target=swapper, daemon=True)
    t.start()
    try:
        order = cases * 2
        random.Random(1).shuffle(order)
        got = run_threads([lambda c=c: work[c[0]](images[c[1]]) for c in order], workers=WORKERS - 1)
    finally:
        stop.set()
        t.join(TIMEOUT)
    assert not t.is_alive(), "set_num_threads hung"
    assert swaps[0] > 4, "the pool was hardly swapped: the test did not test"
    for c, g in zip(order, got):
        assert_same(g, want[c], f"work {c[0]} on image {c[1]}")


def test_kernels_inside_other_kernels_calls_of_set_num_threads(default_threads):
    """``get_num_threads`` and ``set_num_threads`` from many threads at once
    (each a different count), while kernels run: every call returns."""
    im = textured(90, *LARGE)
    want = travrs.slic(im, 300)

    def one(i):
        travrs.set_num_threads(1 + i % 3)
        n = travrs.get_num_threads()
        return n, travrs.slic(im, 300)

    for n, labels in run_threads([lambda i=i: one(i) for i in range(3 * WORKERS)]):
        assert 1 <= n <= 3
        assert_same(labels, want)
