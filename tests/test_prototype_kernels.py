"""TARTS matching kernels (travrs._core) against independent NumPy / OpenCV /
scikit-image references: alignment rules, cosine scores, thresholds, the
one-call frame, reference prototypes, handcrafted patch features."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage.color import rgb2lab
from skimage.filters import threshold_otsu

import travrs
from travrs import _core

# ---------------------------------------------------------------- references


def overlap_areas(labels: np.ndarray, h: int, w: int) -> np.ndarray:
    """K×(h·w) exact overlap areas (in pixels) by supersampling: repeating
    each pixel h×w times puts every cell boundary i·H/h on an integer."""
    H, W = labels.shape
    up = np.repeat(np.repeat(labels, h, axis=0), w, axis=1)
    cell = (np.arange(H * h) // H)[:, None] * w + (np.arange(W * w) // W)[None, :]
    K = labels.max() + 1
    a = np.zeros((K, h * w))
    np.add.at(a, (up.ravel(), cell.ravel()), 1.0)
    return a / (h * w)


def ref_coverage(labels, feats, eta=0.85, code=False):
    H, W = labels.shape
    h, w, D = feats.shape
    areas = overlap_areas(labels, h, w)
    cell_area = (H / h) * (W / w)
    F = feats.reshape(-1, D).astype(np.float64)
    ys, xs = np.mgrid[0:H, 0:W]
    out = np.zeros((areas.shape[0], D))
    for k in range(areas.shape[0]):
        a = areas[k]
        if a.sum() == 0:
            continue
        frac = a / cell_area
        cov = np.flatnonzero(frac >= 0.999) if code else np.flatnonzero(frac > eta)
        if cov.size:
            out[k] = F[cov].mean(0)
            continue
        ties = np.flatnonzero(a >= a.max() - 1e-9 * cell_area)
        if code:
            out[k] = F[ties].mean(0)
            continue
        m = labels == k
        cx, cy = xs[m].mean() + 0.5, ys[m].mean() + 0.5
        centres = np.stack([(ties % w + 0.5) * W / w, (ties // w + 0.5) * H / h], 1)
        d = ((centres - [cx, cy]) ** 2).sum(1)
        out[k] = F[ties[np.argmin(d)]]
    return out


def ref_bilinear(labels, feats):
    H, W = labels.shape
    up = cv2.resize(feats, (W, H), interpolation=cv2.INTER_LINEAR).reshape(H, W, -1)
    K = labels.max() + 1
    out = np.zeros((K, feats.shape[2]))
    for k in range(K):
        m = labels == k
        if m.any():
            out[k] = up[m].mean(0)
    return out


def ref_valley(hist: np.ndarray) -> int:
    """Ng (2006): argmax_t (1 - p_t)(w1 mu1^2 + w2 mu2^2), levels 0..B-1."""
    p = hist / hist.sum()
    i = np.arange(p.size)
    best, arg = -np.inf, -1
    for t in range(p.size - 1):
        w1, w2 = p[: t + 1].sum(), p[t + 1 :].sum()
        if w1 <= 0 or w2 <= 0:
            continue
        m1, m2 = (i[: t + 1] * p[: t + 1]).sum() / w1, (i[t + 1 :] * p[t + 1 :]).sum() / w2
        v = (1 - p[t]) * (w1 * m1**2 + w2 * m2**2)
        if v > best:
            best, arg = v, t
    return arg


def ref_code_valley(scores: np.ndarray) -> int:
    """(1 - p_t) w1 w2 (mu1 - mu2)^2 on 100 bins over (0, 1)."""
    hist, _ = np.histogram(scores, bins=100, range=(0.0, 1.0))
    p = hist / hist.sum()
    i = np.arange(100)
    vals = []
    for t in range(99):
        w1, w2 = p[: t + 1].sum(), p[t + 1 :].sum()
        if w1 <= 0 or w2 <= 0:
            vals.append(-np.inf)
            continue
        m1, m2 = (i[: t + 1] * p[: t + 1]).sum() / w1, (i[t + 1 :] * p[t + 1 :]).sum() / w2
        vals.append((1 - p[t]) * w1 * w2 * (m1 - m2) ** 2)
    return int(np.argmax(vals))


def blocks(H, W, by, bx, jitter_rng=None):
    """A label map of by×bx rectangular blocks, optionally with ragged edges."""
    ys = np.linspace(0, H, by + 1).astype(int)
    xs = np.linspace(0, W, bx + 1).astype(int)
    lab = np.zeros((H, W), np.int32)
    for i in range(by):
        for j in range(bx):
            lab[ys[i] : ys[i + 1], xs[j] : xs[j + 1]] = i * bx + j
    if jitter_rng is not None:  # move random pixels to the label of a neighbour
        for _ in range(H * W // 4):
            y, x = jitter_rng.integers(1, H - 1), jitter_rng.integers(1, W - 1)
            lab[y, x] = lab[y + jitter_rng.integers(-1, 2), x + jitter_rng.integers(-1, 2)]
    return lab


# ---------------------------------------------------------------- alignment


@pytest.mark.parametrize("shape", [(48, 64, 3, 4), (45, 61, 4, 5), (30, 40, 30, 40)])
@pytest.mark.parametrize("rule", ["coverage", "code", "bilinear"])
def test_alignment_matches_reference(rng, shape, rule):
    H, W, h, w = shape
    lab = blocks(H, W, 5, 7, rng)
    feats = rng.standard_normal((h, w, 6)).astype(np.float32)
    got = _core.superpixel_features(lab, feats, rule)
    if rule == "bilinear":
        want = ref_bilinear(lab, feats)
    else:
        want = ref_coverage(lab, feats, code=(rule == "code"))
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_eta_changes_which_patches_count(rng):
    # superpixels of 1.5 x 1.5 patches: each covers one patch fully and others partly
    H, W, h, w = 24, 24, 4, 4
    lab = blocks(H, W, 3, 3)
    feats = rng.standard_normal((h, w, 3)).astype(np.float32)
    for eta in (0.3, 0.6, 0.85):
        np.testing.assert_allclose(
            _core.superpixel_features(lab, feats, "coverage", eta), ref_coverage(lab, feats, eta), atol=1e-6
        )
    assert not np.allclose(
        _core.superpixel_features(lab, feats, "coverage", 0.3), _core.superpixel_features(lab, feats, "coverage", 0.85)
    )


def test_coverage_thresholds_at_their_boundary():
    """The paper counts a patch covered by *more than* η of its area; the
    authors' code at *at least* 0.999. Hand-worked on whole-pixel patches,
    where the covered fractions are exact."""
    # 2x2 grid of 4x4-pixel patches; label 1 covers patch (0, 1) fully and
    # exactly half of patch (0, 0) (its columns 2 and 3).
    lab = np.zeros((8, 8), np.int32)
    lab[0:4, 2:8] = 1
    feats = np.arange(4 * 3, dtype=np.float32).reshape(2, 2, 3)
    np.testing.assert_array_equal(_core.superpixel_features(lab, feats, "coverage", 0.5)[1], feats[0, 1])
    np.testing.assert_allclose(
        _core.superpixel_features(lab, feats, "coverage", 0.49)[1], (feats[0, 0] + feats[0, 1]) / 2, rtol=1e-6
    )
    # 1x2 grid of 40x25-pixel patches (1000 px each); label 1 covers patch 0
    # fully and 999 px (0.999) of patch 1: both count for the code's rule.
    lab = np.zeros((40, 50), np.int32)
    lab[:, :50] = 1
    lab[0, 49] = 0
    feats = np.array([[[1.0, 0.0], [0.0, 3.0]]], np.float32)
    np.testing.assert_allclose(_core.superpixel_features(lab, feats, "code")[1], [0.5, 1.5], rtol=1e-6)
    lab[1, 49] = 0  # 998 px: only patch 0
    np.testing.assert_allclose(_core.superpixel_features(lab, feats, "code")[1], [1.0, 0.0], rtol=1e-6)


def test_small_superpixel_takes_one_patch_nearest_centroid():
    # 2x2 grid of 4x4-pixel patches; label 1 = a 2x2 block straddling all four patches equally
    lab = np.zeros((8, 8), np.int32)
    lab[3:5, 3:5] = 1
    feats = np.arange(4 * 2, dtype=np.float32).reshape(2, 2, 2)
    v = _core.superpixel_features(lab, feats, "coverage")
    # four-way tie, centroid (4, 4) equidistant from all centres -> lowest index: patch (0, 0)
    np.testing.assert_array_equal(v[1], feats[0, 0])
    v = _core.superpixel_features(lab, feats, "code")
    np.testing.assert_allclose(v[1], feats.reshape(4, 2).mean(0))
    lab[3, 5] = 1  # now 2 px in patch (0, 1): the largest overlap wins outright
    np.testing.assert_array_equal(_core.superpixel_features(lab, feats, "coverage")[1], feats[0, 1])


# ---------------------------------------------------------------- one frame


def frame_reference(lab, feats, protos, threshold):
    v = ref_coverage(lab, feats)
    P = np.atleast_2d(protos).astype(np.float64)
    present = np.bincount(lab.ravel(), minlength=v.shape[0]) > 0
    vn = np.linalg.norm(v, axis=1, keepdims=True)
    cos = (v @ P.T) / (np.where(vn == 0, 1, vn) * np.linalg.norm(P, axis=1))
    cos = np.where(vn == 0, 0.0, cos).max(1)
    c = cos[present]
    s = np.zeros_like(cos)
    s[present] = (c - c.min()) / (c.max() - c.min())
    sp = s[present]
    if threshold == "mean":
        pos = s >= sp.mean()
    elif threshold == "median":
        pos = s >= np.median(sp)
    elif threshold == "otsu":
        levels = np.minimum(np.floor(sp * 256), 255).astype(int)
        hist = np.bincount(levels, minlength=256)
        t = int(np.searchsorted(np.arange(256) + 0.5, threshold_otsu(hist=(hist, np.arange(256) + 0.5))))
        pos = np.minimum(np.floor(s * 256), 255) > t
    elif threshold == "valley":
        levels = np.minimum(np.floor(sp * 256), 255).astype(int)
        t = ref_valley(np.bincount(levels, minlength=256).astype(float))
        pos = np.minimum(np.floor(s * 256), 255) > t
    else:
        t = ref_code_valley(sp)
        pos = np.minimum(np.floor(s * 100), 99) > t
    pos &= present
    return s, pos


@pytest.mark.parametrize("threshold", ["valley", "otsu", "mean", "median", "valley-code"])
def test_frame_matches_numpy_composition(rng, threshold):
    H, W = 60, 80
    lab = blocks(H, W, 6, 8, rng)
    feats = rng.standard_normal((6, 8, 16)).astype(np.float32)
    feats[:3] += 2.0  # upper half similar to the prototype
    proto = feats[:3].reshape(-1, 16).mean(0)
    r = _core.match_superpixels(lab, feats, proto, threshold=threshold)
    s, pos = frame_reference(lab, feats, proto, threshold)
    np.testing.assert_allclose(r["scores"], s, atol=1e-6)
    np.testing.assert_array_equal(r["mask"], pos[lab])
    np.testing.assert_allclose(r["similarity"], s[lab].astype(np.float32), atol=1e-6)
    assert r["contrast"] and r["mask"].dtype == bool and r["similarity"].dtype == np.float32
    assert 0.2 < r["mask"].mean() < 0.8


def test_otsu_equals_scikit_image_on_a_histogram(rng):
    scores = np.concatenate([rng.normal(0.2, 0.05, 300), rng.normal(0.7, 0.1, 100)]).clip(0, 1)
    scores = (scores - scores.min()) / (scores.max() - scores.min())
    lab = np.arange(400, dtype=np.int32).reshape(20, 20)
    # one feature per label: a 20x20 grid with 1-pixel patches, 2-D features at angle ~ score
    ang = scores * np.pi / 2
    feats = np.stack([np.cos(ang), np.sin(ang)], -1).reshape(20, 20, 2).astype(np.float32)
    r = _core.match_superpixels(lab, feats, np.array([1.0, 0.0], np.float32), threshold="otsu")
    s = r["scores"].astype(np.float64)
    levels = np.minimum(np.floor(s * 256), 255).astype(int)
    hist = np.bincount(levels, minlength=256)
    t_sk = threshold_otsu(hist=(hist, np.arange(256)))
    # travrs: positive iff level > t, tau = (t + 1) / 256  ->  the same split
    assert r["threshold"] == pytest.approx((t_sk + 1) / 256)
    np.testing.assert_array_equal(r["mask"].ravel(), levels > t_sk)


def test_pixel_weighting_uses_areas(rng):
    H, W = 40, 40
    lab = np.zeros((H, W), np.int32)
    lab[:, 30:] = 1  # a big negative region and three small positive ones
    lab[0:2, 0:2] = 2
    lab[5:7, 0:2] = 3
    lab[10:12, 0:2] = 4
    feats = np.zeros((H, W, 2), np.float32)
    feats[..., 1] = 1.0
    for k, a in [(2, 0.0), (3, 0.1), (4, 0.2), (1, 0.9)]:
        feats[lab == k] = [np.cos(a), np.sin(a)]
    proto = np.array([1.0, 0.0], np.float32)
    r_sp = _core.match_superpixels(lab, feats, proto, threshold="mean")
    r_px = _core.match_superpixels(lab, feats, proto, threshold="mean", weighting="pixel")
    s = r_sp["scores"].astype(np.float64)
    counts = np.bincount(lab.ravel())
    assert r_sp["threshold"] == pytest.approx(s.mean())
    assert r_px["threshold"] == pytest.approx((s * counts).sum() / counts.sum())


def test_constant_similarity_is_target_absent():
    lab = blocks(32, 32, 4, 4)
    feats = np.ones((2, 2, 5), np.float32)
    for proto in (np.ones(5, np.float32), np.eye(5, dtype=np.float32)[0]):
        r = _core.match_superpixels(lab, feats, proto)
        assert not r["contrast"] and r["threshold"] == 1.0
        assert not r["mask"].any() and not r["similarity"].any()
        assert np.isfinite(r["similarity"]).all()
    # a single superpixel has no contrast either
    r = _core.match_superpixels(np.zeros((32, 32), np.int32), np.random.rand(2, 2, 5).astype(np.float32), np.ones(5, np.float32))
    assert not r["contrast"] and not r["mask"].any()


def test_several_prototypes_score_the_best_match(rng):
    lab = blocks(40, 40, 4, 4)
    feats = rng.standard_normal((4, 4, 8)).astype(np.float32)
    P = feats.reshape(16, 8)[[0, 5]]
    r = _core.match_superpixels(lab, feats, P)
    cos = (feats.reshape(16, 8) @ P.T) / (
        np.linalg.norm(feats.reshape(16, 8), axis=1)[:, None] * np.linalg.norm(P, axis=1)
    )
    np.testing.assert_allclose(r["cosine"], cos.max(1), atol=1e-6)
    assert r["scores"][0] == 1.0 and r["scores"][5] == 1.0


def test_bad_inputs_raise_clear_errors():
    lab = np.zeros((16, 16), np.int32)
    f = np.ones((2, 2, 4), np.float32)
    p = np.ones(4, np.float32)
    bad = f.copy()
    bad[1, 0, 2] = np.nan
    with pytest.raises(ValueError, match=r"features: 1 values are NaN or infinite \(first in patch \(1, 0\)\)"):
        _core.match_superpixels(lab, bad, p)
    bad[1, 0, 2] = np.inf
    with pytest.raises(ValueError, match="NaN or infinite"):
        _core.match_superpixels(lab, bad, p)
    with pytest.raises(TypeError, match="features: expected a float32 array"):
        _core.match_superpixels(lab, f.astype(np.float64), p)
    with pytest.raises(TypeError, match="labels: expected an int32 array"):
        _core.match_superpixels(lab.astype(np.int64), f, p)
    with pytest.raises(ValueError, match="feature dimension 3"):
        _core.match_superpixels(lab, f, np.ones(3, np.float32))
    with pytest.raises(ValueError, match="zero vector"):
        _core.match_superpixels(lab, f, np.zeros(4, np.float32))
    with pytest.raises(ValueError, match="prototype 0 holds NaN"):
        _core.match_superpixels(lab, f, np.full(4, np.nan, np.float32))
    with pytest.raises(ValueError, match="at most 16x16 cells"):
        _core.match_superpixels(lab, np.ones((17, 2, 4), np.float32), p)
    with pytest.raises(ValueError, match=r"labels in \[0, 256\)"):
        _core.match_superpixels(lab - 1, f, p)
    with pytest.raises(ValueError, match="alignment: expected"):
        _core.match_superpixels(lab, f, p, alignment="nearest")
    with pytest.raises(ValueError, match="threshold: expected"):
        _core.match_superpixels(lab, f, p, threshold="kmeans")
    with pytest.raises(ValueError, match="eta: expected"):
        _core.match_superpixels(lab, f, p, eta=1.0)
    with pytest.raises(ValueError, match="weighting: expected"):
        _core.match_superpixels(lab, f, p, weighting="area")


def test_segment_frame_checks_features_before_slic(rng):
    img = rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)
    p = np.ones(4, np.float32)
    with pytest.raises(ValueError, match="NaN or infinite"):
        _core.segment_frame(img, np.full((2, 2, 4), np.nan, np.float32), p)
    with pytest.raises(ValueError, match="at most 32x32 cells"):
        _core.segment_frame(img, np.ones((33, 2, 4), np.float32), p)
    with pytest.raises(ValueError, match="n_segments"):
        _core.segment_frame(img, np.ones((2, 2, 4), np.float32), p, n_segments=0)
    with pytest.raises(ValueError, match="n_segments"):
        _core.segment_frame(img, np.ones((2, 2, 4), np.float32), p, n_segments=-3)
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\)"):
        _core.segment_frame(img[..., 0], np.ones((2, 2, 4), np.float32), p)


def test_non_contiguous_inputs_give_the_same_answer(rng):
    lab = blocks(40, 60, 4, 6, rng)
    f = rng.standard_normal((4, 6, 8)).astype(np.float32)
    p = f[0, 0].copy()
    r1 = _core.match_superpixels(lab, f, p)
    lab_f = np.asfortranarray(lab)
    f_nc = np.ascontiguousarray(np.concatenate([f, f], axis=2))[:, :, ::2]
    f_nc[...] = f
    r2 = _core.match_superpixels(lab_f, f_nc, p)
    np.testing.assert_array_equal(r1["mask"], r2["mask"])
    np.testing.assert_array_equal(r1["similarity"], r2["similarity"])


def test_results_do_not_depend_on_thread_count(rng):
    lab = blocks(120, 160, 10, 12, rng)
    f = rng.standard_normal((8, 10, 32)).astype(np.float32)
    p = f[:4].reshape(-1, 32).mean(0)
    out = []
    try:
        for n in (1, 2, 3):
            travrs.set_num_threads(n)
            out.append([_core.match_superpixels(lab, f, p, alignment=a) for a in ("coverage", "code", "bilinear")])
    finally:
        travrs.set_num_threads(0)
    for other in out[1:]:
        for a, b in zip(out[0], other):
            np.testing.assert_array_equal(a["similarity"], b["similarity"])
            np.testing.assert_array_equal(a["mask"], b["mask"])


# ---------------------------------------------------------------- prototypes


def test_reference_prototype_is_the_patch_mean(rng):
    a = rng.standard_normal((3, 4, 6)).astype(np.float32)
    b = rng.standard_normal((2, 5, 6)).astype(np.float32)
    np.testing.assert_allclose(_core.reference_prototypes([a])[0], a.reshape(-1, 6).mean(0), atol=1e-6)
    pooled = np.concatenate([a.reshape(-1, 6), b.reshape(-1, 6)]).mean(0)
    np.testing.assert_allclose(_core.reference_prototypes([a, b])[0], pooled, atol=1e-6)
    for bad in (0, 10_001):  # 0 ran one iteration; beyond 10 000 is a mistyped count
        with pytest.raises(ValueError, match=r"^max_iter: expected an integer in \[1, 10000\]"):
            _core.reference_prototypes([a, b], 2, bad)
    with pytest.raises(ValueError, match="one dimension"):
        _core.reference_prototypes([a, rng.standard_normal((2, 2, 5)).astype(np.float32)])
    bad = a.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN or infinite"):
        _core.reference_prototypes([bad])


def test_kmeans_prototypes_find_clusters(rng):
    d = 8
    centres = np.eye(d, dtype=np.float32)[:3] * 5
    pts = np.concatenate([c + 0.3 * rng.standard_normal((40, d)) for c in centres]).astype(np.float32)
    grid = pts[rng.permutation(len(pts))].reshape(12, 10, d)
    P = _core.reference_prototypes([grid], 3)
    assert P.shape == (3, d)
    # each prototype is the mean of one cluster's points
    lab = np.argmax(grid.reshape(-1, d) @ centres.T, 1)
    want = np.stack([grid.reshape(-1, d)[lab == j].mean(0) for j in range(3)])
    order = np.argmax(P @ centres.T, 1)
    assert sorted(order.tolist()) == [0, 1, 2]
    np.testing.assert_allclose(P, want[order], atol=1e-5)
    np.testing.assert_array_equal(P, _core.reference_prototypes([grid], 3))  # deterministic
    with pytest.raises(ValueError, match="n_prototypes"):
        _core.reference_prototypes([grid], 0)


# ---------------------------------------------------------------- handcrafted features


def test_handcrafted_features_against_numpy(rng):
    H, W, h, w = 40, 56, 3, 4  # fractional cells: 13.33 x 14 px
    img = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3), dtype=np.uint8), (5, 5), 1.5)
    f = _core.handcrafted_features(img, h, w, standardise=False)
    assert f.shape == (h, w, 25) and f.dtype == np.float32
    z = _core.handcrafted_features(img, h, w)  # standardised by the data-free model statistics
    mu, sd = np.array(_core.HANDCRAFTED_CENTRE), np.array(_core.HANDCRAFTED_SCALE)
    np.testing.assert_allclose(z, (f - mu) / sd, rtol=1e-5, atol=1e-5)
    lab = rgb2lab(img)
    L = lab[..., 0].astype(np.float32)
    row = np.minimum(((np.arange(H) + 0.5) * h / H).astype(int), h - 1)
    col = np.minimum(((np.arange(W) + 0.5) * w / W).astype(int), w - 1)
    cell = row[:, None] * w + col[None, :]
    gx = cv2.Sobel(L, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8
    gy = cv2.Sobel(L, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8
    mag = np.hypot(gx, gy)
    theta = np.mod(np.arctan2(gy, gx), np.pi)
    obin = np.minimum((theta / np.pi * 8).astype(int), 7)
    pad = np.pad(L, 1, mode="edge")
    nb = [(1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1)]
    bits = np.stack([pad[1 + dy : 1 + dy + H, 1 + dx : 1 + dx + W] >= L for dx, dy in nb], -1)
    ones = bits.sum(-1)
    trans = (bits != np.roll(bits, 1, axis=-1)).sum(-1)
    lbp = np.where(trans <= 2, ones, 9)
    for c in range(h * w):
        m = cell == c
        got = f.reshape(-1, 25)[c]
        mean, sd = lab[m].mean(0), lab[m].std(0)
        np.testing.assert_allclose(got[:3], [(mean[0] - 50) / 50, mean[1] / 50, mean[2] / 50], atol=2e-4)
        np.testing.assert_allclose(got[3:6], [sd[0] / 25 - 0.2, sd[1] / 10 - 0.1, sd[2] / 10 - 0.1], atol=2e-4)
        hist = np.bincount(obin[m], weights=mag[m], minlength=8)
        np.testing.assert_allclose(got[6:14], hist / hist.sum() - 1 / 8, atol=2e-3)
        np.testing.assert_allclose(got[14], np.log1p(mag[m].mean()) / np.log(11) - 0.5, atol=1e-3)
        np.testing.assert_allclose(got[15:], np.bincount(lbp[m], minlength=10) / m.sum() - 0.1, atol=0.03)


def test_random_inputs_never_panic_or_give_nan(rng):
    """Odd sizes, grids from 1x1 to one patch per pixel, labels from one to one
    per pixel, zero features: always a finite answer in [0, 1]."""
    for trial in range(40):
        H, W = int(rng.integers(1, 40)), int(rng.integers(1, 40))
        h, w = int(rng.integers(1, H + 1)), int(rng.integers(1, W + 1))
        n = int(rng.integers(1, H * W + 1))
        lab = rng.integers(0, n, (H, W)).astype(np.int32)
        feats = rng.standard_normal((h, w, 3)).astype(np.float32)
        if trial % 5 == 0:
            feats[rng.random((h, w)) < 0.5] = 0.0  # zero vectors: cosine 0
        for a in ("coverage", "code", "bilinear"):
            for t in ("valley", "otsu", "mean", "median", "valley-code"):
                r = _core.match_superpixels(lab, feats, np.ones(3, np.float32), a, 0.85, t)
                assert r["mask"].shape == (H, W) and r["mask"].dtype == bool
                s = r["similarity"]
                assert np.isfinite(s).all() and s.min() >= 0.0 and s.max() <= 1.0
                assert np.isfinite(r["threshold"])
