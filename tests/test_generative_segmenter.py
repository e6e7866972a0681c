"""travrs.GenerativeSegmenter: the fused pipeline against the separate
kernels, defined results on bad input, video mode, and accuracy on the
Static Traversability images (protocol "static")."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import travrs
from travrs.datasets import load_labelled

HAS_FH = hasattr(travrs._core, "felzenszwalb")
needs_fh = pytest.mark.skipif(not HAS_FH, reason="travrs.felzenszwalb is not in this build")
HAS_SLIC = hasattr(travrs._core, "slic")


def grid_labels(h, w, step=16):
    bw = -(-w // step)
    yy, xx = np.mgrid[0:h, 0:w]
    return ((xx // step) + bw * (yy // step)).astype(np.int32)


def scene(rng, h=120, w=160):
    """A textured grey floor at the bottom, coloured walls above."""
    img = np.empty((h, w, 3), np.uint8)
    noise = rng.integers(0, 16, (h, w, 1))
    floor = np.array([120, 118, 115]) + noise
    img[:] = np.where(np.arange(w)[None, :, None] < w // 2, [200, 60, 40], [40, 90, 220]) + noise // 2
    img[h // 2 :] = floor[h // 2 :]
    truth = np.zeros((h, w), bool)
    truth[h // 2 :] = True
    return img.astype(np.uint8), truth


def static_images(shared_data):
    return list(load_labelled(shared_data / "static-traversability", "static"))


# ----------------------------------------------------------------------------
# API and consistency with the separate kernels
# ----------------------------------------------------------------------------


def test_defaults_are_the_papers():
    p = travrs.GenerativeSegmenter().params
    assert (p["superpixels"], p["sigma"], p["k"], p["min_size"], p["grey"]) == ("felzenszwalb", 0.5, 100.0, 100, False)
    assert p["cues"] == travrs.CUES and p["safe_window"] is None
    assert (p["init"], p["truncation"], p["obstacle_rate"], p["max_iter"]) == ("fixed", "mle", "free", 10)
    assert p["temporal"] is False and p["post_filter"] is None
    assert travrs.paper_safe_window(120, 160) == (53, 103, 53, 15)


def test_result_fields_and_consistency(rng):
    img, truth = scene(rng)
    labels = grid_labels(*img.shape[:2])
    r = travrs.GenerativeSegmenter().segment(img, labels=labels)
    h, w = img.shape[:2]
    n = labels.max() + 1
    assert r.mask.shape == (h, w) and r.mask.dtype == bool
    assert r.probability.shape == (h, w) and r.probability.dtype == np.float32
    assert r.log_ratio.dtype == np.float32 and np.all(np.isfinite(r.log_ratio))
    assert r.labels.dtype == np.int32 and r.cues.shape == (n, 6)
    assert r.safe_window == travrs.paper_safe_window(h, w)
    assert set(r.timings) >= {"superpixels", "descriptors", "cues", "em", "paint", "total"}
    assert r.params["outcome"] == "fitted"
    assert (r.mask == truth).mean() > 0.95
    # painted maps are the per-superpixel values
    np.testing.assert_array_equal(r.mask, r.log_ratio >= 0)
    np.testing.assert_array_equal(r.log_ratio, r.superpixel_log_ratio.astype(np.float32)[labels])
    with np.errstate(over="ignore"):
        expected = 1 / (1 + np.exp(-r.log_ratio.astype(np.float64)))
    np.testing.assert_allclose(r.probability, expected, rtol=1e-6, atol=1e-7)
    # the fused pipeline equals the separate kernels
    np.testing.assert_allclose(r.cues, travrs.traversability_cues(img, labels), rtol=1e-12)
    hs = travrs.superpixel_histograms(img, labels)
    fit = travrs.fit_generative_model(r.cues, hs["sizes"], hs["rows"], h, window_overlap=hs["window_overlap"])
    np.testing.assert_allclose(fit["rates"], r.params["rates"], rtol=1e-12)
    np.testing.assert_allclose(fit["log_ratio"], r.superpixel_log_ratio, rtol=1e-12)
    lr = travrs.generative_log_ratio(r.cues, r.params["rates"], r.params["g_max"], hs["rows"], h, r.params["lambda"])
    np.testing.assert_allclose(lr, r.superpixel_log_ratio, rtol=1e-9, atol=1e-9)


@needs_fh
def test_own_superpixels_in_one_call(shared_data):
    """segment(image) runs Felzenszwalb inside the fused pipeline: the same
    labels as travrs.felzenszwalb, the same result as passing them."""
    img = next(iter(static_images(shared_data))).image
    for kw in [{}, dict(grey=True, k=150.0, min_size=50, sigma=0.8)]:
        seg = travrs.GenerativeSegmenter(**kw)
        r = seg.segment(img)
        p = seg.params
        labels = travrs.felzenszwalb(img, sigma=p["sigma"], k=p["k"], min_size=p["min_size"], grey=p["grey"])
        np.testing.assert_array_equal(r.labels, labels)
        np.testing.assert_array_equal(seg.superpixels(img), labels)
        again = travrs.GenerativeSegmenter(**kw).segment(img, labels=labels)
        np.testing.assert_array_equal(r.log_ratio, again.log_ratio)
        assert r.timings["superpixels"] > 0


@needs_fh
def test_bad_image_with_own_superpixels():
    seg = travrs.GenerativeSegmenter()
    with pytest.raises(ValueError, match="safe window"):
        seg.segment(np.zeros((5, 5, 3), np.uint8))
    with pytest.raises(TypeError, match="image"):
        seg.segment(np.zeros((20, 20, 3), np.float32))
    with pytest.raises(ValueError, match="safe_window"):
        travrs.GenerativeSegmenter(safe_window=(0, 0, 500, 5)).segment(np.zeros((20, 20, 3), np.uint8))
    r = seg.segment(np.full((120, 160, 3), 50, np.uint8))
    assert r.params["outcome"] == "all_traversable" and r.mask.all()


def test_cue_subset(rng):
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2])
    r = travrs.GenerativeSegmenter(cues=["saturation", "lbp"]).segment(img, labels=labels)
    assert r.params["active"] == ["saturation", "lbp"]
    hs = travrs.superpixel_histograms(img, labels)
    use = [c in ("saturation", "lbp") for c in travrs.CUES]
    fit = travrs.fit_generative_model(r.cues, hs["sizes"], hs["rows"], 120, window_overlap=hs["window_overlap"], use_cues=use)
    np.testing.assert_allclose(fit["log_ratio"], r.superpixel_log_ratio, rtol=1e-12)


def test_post_filter_is_closing_then_median(rng):
    img, _ = scene(rng)
    img[30:34, 10:14] = 120  # a floor-like speck in the wall
    labels = grid_labels(*img.shape[:2], step=4)
    raw = travrs.GenerativeSegmenter().segment(img, labels=labels)
    filt = travrs.GenerativeSegmenter(post_filter="morphology", post_filter_size=5).segment(img, labels=labels)
    m = raw.mask.astype(np.uint8) * 255
    ref = cv2.medianBlur(cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8), borderType=cv2.BORDER_REPLICATE), 5) > 127
    np.testing.assert_array_equal(filt.mask, ref)
    np.testing.assert_array_equal(filt.probability, raw.probability)


def test_random_initialisation_is_reproducible(rng):
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2])
    a = travrs.GenerativeSegmenter(init="random", seed=9, max_iter=0)
    b = travrs.GenerativeSegmenter(init="random", seed=9, max_iter=0)
    ra1, ra2 = a.segment(img, labels=labels), a.segment(img, labels=labels)
    rb1 = b.segment(img, labels=labels)
    np.testing.assert_array_equal(ra1.params["rates"], rb1.params["rates"])
    assert not np.array_equal(ra1.params["rates"], ra2.params["rates"])  # each frame draws anew
    a.reset()
    np.testing.assert_array_equal(a.segment(img, labels=labels).params["rates"], ra1.params["rates"])


def test_thread_count_does_not_change_results(rng):
    img, _ = scene(rng, 240, 320)
    labels = grid_labels(240, 320, 12)
    try:
        travrs.set_num_threads(1)
        a = travrs.GenerativeSegmenter().segment(img, labels=labels)
        travrs.set_num_threads(2)
        b = travrs.GenerativeSegmenter().segment(img, labels=labels)
    finally:
        travrs.set_num_threads(0)
    np.testing.assert_array_equal(a.log_ratio, b.log_ratio)
    np.testing.assert_array_equal(a.params["rates"], b.params["rates"])


# ----------------------------------------------------------------------------
# Video (temporal) mode
# ----------------------------------------------------------------------------


def test_temporal_mode_carries_parameters(rng):
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2])
    seg = travrs.GenerativeSegmenter(temporal=True)
    assert seg.state is None
    first = seg.segment(img, labels=labels)
    assert first.params["iterations"] > 1
    state = seg.state
    assert state is not None
    np.testing.assert_array_equal(state["rates"], first.params["rates"])
    second = seg.segment(img, labels=labels)
    assert second.params["iterations"] == 1
    # one EM step from the carried model is exactly one step of the kernel
    hs = travrs.superpixel_histograms(img, labels)
    step = travrs.fit_generative_model(
        second.cues, hs["sizes"], hs["rows"], 120, rates=state["rates"], g_max=state["g_max"], lam=state["lambda"], max_iter=1
    )
    np.testing.assert_allclose(step["rates"], second.params["rates"], rtol=1e-12)
    seg.reset()
    assert seg.state is None
    assert seg.segment(img, labels=labels).params["iterations"] == first.params["iterations"]
    three = travrs.GenerativeSegmenter(temporal=True, temporal_steps=3)
    three.segment(img, labels=labels)
    assert three.segment(img, labels=labels).params["iterations"] <= 3


def test_temporal_mode_keeps_state_over_a_degenerate_frame(rng):
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2])
    seg = travrs.GenerativeSegmenter(temporal=True)
    seg.segment(img, labels=labels)
    before = seg.state
    flat = np.full_like(img, 90)
    r = seg.segment(flat, labels=labels)
    assert r.params["outcome"] == "all_traversable"
    np.testing.assert_array_equal(seg.state["rates"], before["rates"])


# ----------------------------------------------------------------------------
# Bad input: a clear error or a defined, documented result
# ----------------------------------------------------------------------------


def test_image_too_small_for_the_safe_window():
    seg = travrs.GenerativeSegmenter()
    for shape in [(2, 2, 3), (7, 50, 3), (50, 2, 3)]:
        img = np.zeros(shape, np.uint8)
        with pytest.raises(ValueError, match="safe window"):
            seg.segment(img, labels=np.zeros(shape[:2], np.int32))
    with pytest.raises(ValueError, match="rows"):
        travrs.paper_safe_window(7, 50)


def test_safe_window_outside_the_image(rng):
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2])
    for win in [(150, 100, 20, 10), (0, 115, 10, 10), (10, 10, 0, 5)]:
        with pytest.raises(ValueError, match="safe_window"):
            travrs.GenerativeSegmenter(safe_window=win).segment(img, labels=labels)


def test_superpixel_free_image(rng):
    img, _ = scene(rng)
    r = travrs.GenerativeSegmenter().segment(img, labels=np.full(img.shape[:2], -1, np.int32))
    assert r.params["outcome"] == "no_superpixels" and r.params["reasons"]
    assert not r.mask.any() and np.all(r.probability == 0) and np.all(np.isfinite(r.log_ratio))
    assert r.cues.shape == (0, 6)


def test_all_cues_identical():
    seg = travrs.GenerativeSegmenter()
    img = np.full((120, 160, 3), 77, np.uint8)
    for labels in [np.zeros((120, 160), np.int32), grid_labels(120, 160)]:
        r = seg.segment(img, labels=labels)
        assert r.params["outcome"] == "all_traversable"
        assert any("traversable" in s for s in r.params["reasons"])
        assert r.mask.all() and np.all(r.probability == 1) and np.all(np.isfinite(r.log_ratio))


def _unequal_labels(h, w, rng):
    """Superpixels of unequal sizes: rectangles cut at random columns and rows."""
    cols = np.sort(rng.choice(np.arange(1, w), 9, replace=False))
    rows = np.sort(rng.choice(np.arange(1, h), 5, replace=False))
    return (np.searchsorted(cols, np.arange(w), side="right")[None, :]
            + 10 * np.searchsorted(rows, np.arange(h), side="right")[:, None]).astype(np.int32)


def test_uniform_image_with_unequal_superpixels_is_all_traversable(rng):
    """Histograms proportional to the window's have G = 0; the closed form
    left about 1e-15 when the counts differed, and that noise was fitted as
    a cue (rates at the bound, half the image refused)."""
    img = np.full((120, 160, 3), 90, np.uint8)
    r = travrs.GenerativeSegmenter().segment(img, labels=_unequal_labels(120, 160, rng))
    assert np.all(r.cues == 0.0)
    assert r.params["outcome"] == "all_traversable" and r.mask.all()


def test_grey_image_leaves_the_colour_cues_out(rng):
    """Grey input (R = G = B) has constant colour cues: the result is the one
    the three texture cues alone give, whatever the superpixel sizes."""
    colour, _ = scene(rng)
    grey = np.repeat(cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)[:, :, None], 3, axis=2)
    texture = ["gradient_magnitude", "gradient_orientation", "lbp"]
    assert set(texture) < set(travrs.CUES)
    labels = _unequal_labels(120, 160, rng)
    for lab in [labels, None]:
        r = travrs.GenerativeSegmenter().segment(grey, labels=lab)
        assert set(r.params["active"]) <= set(texture), r.params["active"]
        want = travrs.GenerativeSegmenter(cues=texture).segment(grey, labels=lab)
        np.testing.assert_array_equal(r.mask, want.mask)
        np.testing.assert_allclose(r.log_ratio, want.log_ratio, rtol=1e-6, atol=1e-6)


def test_rates_that_run_to_infinity(rng):
    """Floor superpixels identical to the safe window (every cue 0): the
    traversable rates' MLE is infinite; they stop at their bound, the reason
    is reported, and the outputs stay finite. (The floor superpixels that
    touch the noise above differ from the window in texture and, with the
    traversable class a near point mass, are not traversable.)"""
    img = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
    img[64:] = 120
    labels = grid_labels(120, 160)
    r = travrs.GenerativeSegmenter().segment(img, labels=labels)
    assert any("bound" in s for s in r.params["reasons"])
    assert np.all(np.isfinite(r.params["rates"])) and np.all(np.isfinite(r.log_ratio))
    assert r.mask[80:].all() and r.mask[:64].mean() < 0.05


def test_never_nan(rng):
    seg = travrs.GenerativeSegmenter()
    for _ in range(10):
        h, w = rng.integers(8, 60, 2)
        img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        if rng.random() < 0.5:
            img = cv2.GaussianBlur(img, (0, 0), 3)
        labels = rng.integers(-1, rng.integers(1, 30), (h, w)).astype(np.int32)
        r = seg.segment(img, labels=labels)
        for a in (r.probability, r.log_ratio, r.cues, r.params["rates"], r.params["g_max"]):
            assert not np.any(np.isnan(a))
        assert np.all(np.isfinite(r.log_ratio)) and np.all((r.probability >= 0) & (r.probability <= 1))


def test_bad_arguments(rng):
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2])
    seg = travrs.GenerativeSegmenter()
    with pytest.raises(TypeError, match="image"):
        seg.segment(img.astype(np.float64), labels=labels)
    with pytest.raises(TypeError, match="labels"):
        seg.segment(img, labels=labels.astype(np.float32))
    with pytest.raises(ValueError, match="labels"):
        seg.segment(img, labels=labels[:-1])
    with pytest.raises(ValueError, match="labels"):
        seg.segment(img, labels=np.full(labels.shape, labels.size, np.int32))
    bad = [
        dict(superpixels="watershed"),
        dict(cues=["colour"]),
        dict(cues=[]),
        dict(cues=["hue", "lbp", "hue"]),
        dict(max_iter=-1),
        dict(tol=-1.0),
        dict(temporal=True, temporal_steps=0),
        dict(truncation="exact"),
        dict(obstacle_rate="down"),
        dict(init="zeros"),
        dict(seed=-1),
        dict(floor=0.0),
        dict(post_filter="opening"),
        dict(post_filter="morphology", post_filter_size=4),
        dict(k=0.0),
        dict(sigma=-1.0),
        dict(superpixels="slic", n_segments=0),
        dict(safe_window=(-1, 0, 5, 5)),
    ]
    for kw in bad:
        name = next(iter(kw)) if next(iter(kw)) != "post_filter" or len(kw) == 1 else "post_filter_size"
        if kw.get("temporal"):
            name = "temporal_steps"
        if kw.get("superpixels") == "slic":
            name = "n_segments"
        with pytest.raises(ValueError, match=name):
            travrs.GenerativeSegmenter(**kw)


def test_labels_outside_int32_are_an_error_not_wrapped(rng):
    # astype(int32) used to wrap them onto valid labels silently.
    img, _ = scene(rng)
    labels = grid_labels(*img.shape[:2]).astype(np.int64)
    seg = travrs.GenerativeSegmenter()
    for bad in (labels + 2**32, labels - 2**32, labels.astype(np.uint64) + np.uint64(2**63)):
        with pytest.raises(ValueError, match="^labels: expected labels that fit int32"):
            seg.segment(img, labels=bad)
    r = seg.segment(img, labels=labels)  # int64 values that fit: read, and returned as int32
    assert r.labels.dtype == np.int32 and np.array_equal(r.labels, labels)


def test_parameters_of_the_wrong_kind_are_named_not_coerced():
    # int(1.5), bool("no") and list("hue") used to pass silently.
    wrong_type = [
        dict(min_size=1.5),
        dict(n_segments=2.9),
        dict(max_iter=2.0),
        dict(temporal_steps=True),
        dict(seed=True),
        dict(grey="no"),
        dict(temporal="no"),
        dict(sigma="x"),
        dict(k=None),
        dict(cues="hue"),
        dict(cues=["hue", 3]),
        dict(safe_window=(1.5, 2.5, 3.7, 4.2)),
        dict(safe_window=(0, 0, 1)),
        dict(post_filter_size=5.0),
    ]
    for kw in wrong_type:
        name = next(iter(kw))
        with pytest.raises(TypeError, match=f"^{name}"):
            travrs.GenerativeSegmenter(**kw)
    out_of_range = [dict(min_size=2**64), dict(max_iter=2**63), dict(seed=2**64), dict(floor=1.0),
                    dict(sigma=float("nan")), dict(compactness=float("inf"))]
    for kw in out_of_range:
        name = next(iter(kw))
        with pytest.raises(ValueError, match=f"^{name}"):
            travrs.GenerativeSegmenter(**kw)
    # NumPy scalars are numbers and flags like any other.
    seg = travrs.GenerativeSegmenter(min_size=np.int64(50), sigma=np.float32(0.5), grey=np.bool_(True))
    assert seg.params["min_size"] == 50 and seg.params["grey"] is True


# ----------------------------------------------------------------------------
# Accuracy on the Static Traversability images and the initialisation
# experiment (the paper's §3.1.2), with travrs's own superpixels
# ----------------------------------------------------------------------------


@needs_fh
def test_static_accuracy(shared_data):
    """Mean pixel accuracy on the 50 labelled images (protocol "static"); the
    paper reports 91.62% (std 8.78%) on its 100."""
    images = static_images(shared_data)
    assert len(images) == 50
    accs = {}
    for name, kw in [("default (colour superpixels)", {}), ("grey superpixels (the authors')", dict(grey=True))]:
        seg = travrs.GenerativeSegmenter(**kw)
        a = np.array([(seg.segment(li.image).mask == li.positive).mean() for li in images])
        accs[name] = a
        print(f"\nstatic, {name}: mean {100 * a.mean():.2f}%, std {100 * a.std():.2f}%, worst {100 * a.min():.1f}%")
    assert accs["default (colour superpixels)"].mean() >= 0.916


@needs_fh
def test_initialisation_experiment_is_stable(shared_data):
    """§3.1.2: random initialisations (rates in [0.01, 10.01] on each cue's
    scale, at most 10 iterations). The full experiment (100 draws per image) is in the
    benchmark script; here 10 draws on 10 images: most images converge to at
    most two distinct results, and the mean accuracy stays high."""
    images = static_images(shared_data)[::5]
    stable = 0
    accs = []
    for li in images:
        seg = travrs.GenerativeSegmenter(init="random", seed=1)
        labels = seg.superpixels(li.image)
        masks = set()
        for _ in range(10):
            r = seg.segment(li.image, labels=labels)
            masks.add(r.mask.tobytes())
            accs.append((r.mask == li.positive).mean())
        stable += len(masks) <= 2
    print(f"\n{stable}/{len(images)} images converge to <= 2 results; mean accuracy {100 * np.mean(accs):.2f}%")
    assert stable >= 5
    assert np.mean(accs) > 0.8


@needs_fh
def test_temporal_mode_on_the_corridor_video(shared_data):
    """The paper's video mode on the robot's own corridor run (no labels):
    one EM step per frame after the first, finite outputs, the floor in
    front of the robot traversable, the top of the frame (walls) not."""
    cap = cv2.VideoCapture(str(shared_data / "corridor-video" / "corridor_160x120.avi"))
    seg = travrs.GenerativeSegmenter(temporal=True)
    bottom, top = [], []
    for i in range(100):
        ok, frame = cap.read()
        assert ok
        r = seg.segment(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
        assert r.params["iterations"] == (1 if i else r.params["iterations"])
        assert np.all(np.isfinite(r.log_ratio))
        x, y, w, h = r.safe_window
        bottom.append(r.mask[y : y + h, x : x + w].mean())
        top.append(r.mask[:10].mean())
    cap.release()
    assert np.mean(bottom) > 0.85 and np.mean(top) < 0.2


# ----------------------------------------------------------------------------
# Sequences: frames in parallel, EM in order
# ----------------------------------------------------------------------------


def moving_scene(rng, n, h=96, w=128):
    """Frames of `scene` whose floor edge rises a row per frame, fresh noise each."""
    frames = []
    for t in range(n):
        img, _ = scene(rng, h, w)
        img[h // 2 - t : h // 2] = img[h // 2 :][: t] if t else img[h // 2 - t : h // 2]
        frames.append(np.ascontiguousarray(img))
    return frames


def assert_same_results(got, expected):
    assert len(got) == len(expected)
    for i, (g, e) in enumerate(zip(got, expected)):
        for field in ("mask", "probability", "log_ratio", "labels", "cues", "sizes", "rows", "superpixel_log_ratio"):
            np.testing.assert_array_equal(getattr(g, field), getattr(e, field), err_msg=f"frame {i}: {field}")
        for key in ("rates", "g_max", "lambda", "iterations", "converged", "active", "outcome", "reasons"):
            np.testing.assert_array_equal(g.params[key], e.params[key], err_msg=f"frame {i}: {key}")
        assert g.safe_window == e.safe_window


@needs_fh
@pytest.mark.parametrize(
    "kw",
    [dict(temporal=True), dict(), dict(init="random", seed=3, temporal=True), dict(temporal=True, post_filter="morphology")],
    ids=["temporal", "single", "random-temporal", "post-filter"],
)
def test_a_sequence_is_the_frames_segmented_in_turn(rng, kw):
    frames = moving_scene(rng, 11)
    one = travrs.GenerativeSegmenter(**kw)
    expected = [one.segment(f) for f in frames]
    try:
        for threads, batch in [(1, None), (2, 4), (2, 1), (3, 100)]:
            travrs.set_num_threads(threads)
            seg = travrs.GenerativeSegmenter(**kw)
            # A generator, as a video reader gives: read one batch ahead.
            got = list(seg.segment_sequence((f for f in frames), batch_size=batch))
            assert_same_results(got, expected)
            if kw.get("temporal"):
                np.testing.assert_array_equal(seg.state["rates"], one.state["rates"])
    finally:
        travrs.set_num_threads(0)
    # Stage timings are the frame's own and add up to its total.
    t = got[3].timings
    assert t["superpixels"] > 0 and t["total"] == pytest.approx(sum(v for k, v in t.items() if k != "total"))


@pytest.mark.skipif(not HAS_SLIC, reason="travrs.slic is not in this build")
def test_a_slic_sequence_is_segmented_frame_by_frame(rng):
    frames = moving_scene(rng, 3)
    seg = travrs.GenerativeSegmenter(superpixels="slic", temporal=True)
    expected = [seg.segment(f) for f in frames]
    got = list(travrs.GenerativeSegmenter(superpixels="slic", temporal=True).segment_sequence(frames))
    assert_same_results(got, expected)


@needs_fh
def test_a_sequence_stops_at_a_bad_frame(rng):
    frames = moving_scene(rng, 6)
    bad = frames[:3] + [np.zeros((4, 4, 3), np.uint8)] + frames[3:]
    seg = travrs.GenerativeSegmenter(temporal=True)
    it = seg.segment_sequence(bad, batch_size=8)
    with pytest.raises(ValueError, match=r"images\[3\]: expected at least 3 columns"):
        list(it)
    # The frames before the bad one were run: the state is theirs.
    ref = travrs.GenerativeSegmenter(temporal=True)
    for f in frames[:3]:
        ref.segment(f)
    np.testing.assert_array_equal(seg.state["rates"], ref.state["rates"])
    # A frame of the wrong type is named by its place in the batch.
    with pytest.raises(TypeError, match=r"images\[1\]"):
        list(travrs.GenerativeSegmenter().segment_sequence([frames[0], frames[1].astype(np.float32)]))
    for bad_size in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="batch_size"):
            travrs.GenerativeSegmenter().segment_sequence(frames, batch_size=bad_size)  # raised at the call
    assert list(travrs.GenerativeSegmenter().segment_sequence([])) == []


@needs_fh
def test_small_frames_give_the_same_results_whatever_the_thread_setting(rng):
    """Frames below trav_core::SEQUENTIAL_PIXELS run on the calling thread
    instead of the configured pool: the results must not change."""
    frames = moving_scene(rng, 3)
    results = {}
    try:
        for threads in (0, 1, 2):
            travrs.set_num_threads(threads)
            seg = travrs.GenerativeSegmenter(temporal=True)
            results[threads] = ([seg.segment(f) for f in frames], [travrs.felzenszwalb(f) for f in frames])
    finally:
        travrs.set_num_threads(0)
    for threads in (1, 2):
        assert_same_results(results[threads][0], results[0][0])
        for a, b in zip(results[threads][1], results[0][1]):
            np.testing.assert_array_equal(a, b)


def test_paper_safe_window_takes_integer_sizes():
    assert travrs.paper_safe_window(120, 160) == (53, 120 - 17, 53, 15)
    for h, w in ((float("nan"), 160), (120.5, 160), ("a", 3)):
        with pytest.raises(TypeError, match="^(height|width): expected an integer"):
            travrs.paper_safe_window(h, w)
