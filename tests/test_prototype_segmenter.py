"""PrototypeSegmenter (TARTS §3.3–3.5.2) seen from Python: a synthetic scene
of known geometry, the reference forms, the EMA update, several prototypes,
and every bad input of the task (each a defined result or a clear error)."""

from __future__ import annotations

import numpy as np
import pytest
from skimage.segmentation import slic as sk_slic

import travrs
from travrs import _core


def square_superpixels(size: int = 8):
    def f(image: np.ndarray) -> np.ndarray:
        H, W = image.shape[:2]
        ys, xs = np.mgrid[0:H, 0:W]
        return ((ys // size) * ((W + size - 1) // size) + xs // size).astype(np.int32)

    return f


def scene(rng, H=128, W=160, split=64):
    """Top: green grass-like noise; bottom (rows >= split): brown trail with
    horizontal stripes. Returns the image and the true trail mask."""
    img = np.empty((H, W, 3), np.float64)
    img[:split] = [60, 140, 50] + rng.normal(0, 25, (split, W, 3))
    stripes = 20 * np.sin(np.arange(H - split) / 2.0)[:, None, None]
    img[split:] = [150, 110, 70] + stripes + rng.normal(0, 5, (H - split, W, 3))
    truth = np.zeros((H, W), bool)
    truth[split:] = True
    return np.clip(img, 0, 255).astype(np.uint8), truth


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


@pytest.fixture
def backbone():
    return travrs.HandcraftedBackbone(patch_size=16)


def reference_crop(rng):
    img, _ = scene(rng)
    return img[80:128, 16:144]  # trail only: 48 x 128 = 3 x 8 patches


@pytest.mark.parametrize("threshold", ["valley", "otsu", "mean", "valley-code"])
@pytest.mark.parametrize("alignment", ["coverage", "code", "bilinear"])
def test_finds_the_trail(rng, backbone, threshold, alignment):
    seg = travrs.PrototypeSegmenter(backbone, reference_crop(rng), threshold=threshold, alignment=alignment,
                                    superpixels=square_superpixels())
    img, truth = scene(rng)
    r = seg.segment(img)
    assert iou(r.mask, truth) > 0.9, (threshold, alignment, iou(r.mask, truth))
    assert r.mask.shape == truth.shape and r.mask.dtype == bool
    assert r.similarity.dtype == np.float32 and np.isfinite(r.similarity).all()
    assert r.similarity.min() == 0.0 and r.similarity.max() == 1.0
    assert r.labels.dtype == np.int32 and r.labels.shape == truth.shape
    np.testing.assert_array_equal(r.features, backbone(img))
    assert isinstance(r.threshold, float) and 0.0 < r.threshold <= 1.0
    # the mask is the thresholded similarity of each superpixel
    if threshold in ("mean",):
        np.testing.assert_array_equal(r.mask, r.similarity >= r.threshold)


def test_with_slic_superpixels(rng, backbone):
    seg = travrs.PrototypeSegmenter(
        backbone, reference_crop(rng), superpixels=lambda im: sk_slic(im, 100, compactness=30, start_label=0)
    )
    img, truth = scene(rng)
    assert iou(seg.segment(img).mask, truth) > 0.85


def test_built_in_slic_in_one_call(rng, backbone):
    seg = travrs.PrototypeSegmenter(backbone, reference_crop(rng), n_segments=100)
    img, truth = scene(rng)
    r = seg.segment(img)
    assert iou(r.mask, truth) > 0.85
    assert r.times["slic"] > 0.0
    # the fused call is travrs.slic followed by match_superpixels
    labels = travrs.slic(img, 100, 30.0)
    np.testing.assert_array_equal(r.labels, labels)
    m = _core.match_superpixels(labels, r.features, np.atleast_2d(seg.prototype))
    np.testing.assert_array_equal(r.mask, m["mask"])
    np.testing.assert_array_equal(r.similarity, m["similarity"])
    assert r.threshold == m["threshold"]


def test_reference_forms(rng, backbone):
    ref = reference_crop(rng)
    ref2 = reference_crop(rng)
    one = travrs.PrototypeSegmenter(backbone, ref, superpixels=square_superpixels())
    np.testing.assert_allclose(one.prototype, backbone(ref).reshape(-1, 25).mean(0), atol=1e-6)
    assert one.prototype.shape == (25,) and one.prototype.dtype == np.float32
    two = travrs.PrototypeSegmenter(backbone, [ref, ref2[:32]], superpixels=square_superpixels())
    pooled = np.concatenate([backbone(ref).reshape(-1, 25), backbone(ref2[:32]).reshape(-1, 25)]).mean(0)
    np.testing.assert_allclose(two.prototype, pooled, atol=1e-6)
    vec = travrs.PrototypeSegmenter(backbone, one.prototype.astype(np.float64), superpixels=square_superpixels())
    img, _ = scene(rng)
    np.testing.assert_array_equal(vec.segment(img).mask, one.segment(img).mask)


def test_several_prototypes(rng, backbone):
    img, truth = scene(rng)
    ref = img[48:128]  # grass strip on top of the trail: one mean mixes both
    single = travrs.PrototypeSegmenter(backbone, ref[32:], superpixels=square_superpixels())
    multi = travrs.PrototypeSegmenter(backbone, ref[32:], n_prototypes=3, superpixels=square_superpixels())
    assert multi.prototype.ndim == 2 and 1 <= multi.prototype.shape[0] <= 3
    assert multi.prototype.shape[1] == 25
    r = multi.segment(img)
    assert iou(r.mask, truth) > 0.85 and np.isfinite(r.similarity).all()
    # each superpixel scores its best prototype: cosine per label from the aligned features
    v = _core.superpixel_features(r.labels, r.features).astype(np.float64)
    P = multi.prototype.astype(np.float64)
    cos = (v @ P.T) / (np.linalg.norm(v, axis=1)[:, None] * np.linalg.norm(P, axis=1))
    np.testing.assert_allclose(r.cosine, cos.max(1), atol=1e-5)
    assert single.segment(img).mask.shape == truth.shape


def test_ema_update(rng, backbone):
    seg = travrs.PrototypeSegmenter(backbone, reference_crop(rng), superpixels=square_superpixels())
    p0 = seg.prototype.astype(np.float64)
    f = rng.standard_normal(25)
    change = seg.update(f, momentum=0.9)
    want = 0.9 * p0 + 0.1 * f
    np.testing.assert_allclose(seg.prototype, want, atol=1e-6)
    assert change == pytest.approx(np.linalg.norm(want - p0), rel=1e-6)
    assert seg.update(f, momentum=1.0) == 0.0
    with pytest.raises(ValueError, match=r"feature: expected shape \(25,\)"):
        seg.update(np.ones(24))
    with pytest.raises(ValueError, match="NaN or infinite"):
        seg.update(np.full(25, np.nan))
    with pytest.raises(ValueError, match="momentum"):
        seg.update(f, momentum=1.5)
    before = seg.prototype.copy()
    with pytest.raises(ValueError, match="zero vector"):
        seg.update(-9.0 * seg.prototype.astype(np.float64), momentum=0.9)
    np.testing.assert_array_equal(seg.prototype, before)
    # Finite in float64, infinite once stored as float32: used to be stored
    # as inf (and 1e200 was called a zero vector, its norm overflowing).
    for big, m in [(1e39, 0.0), (1e200, 0.5)]:
        with pytest.raises(ValueError, match="beyond float32's range"):
            seg.update(np.full(25, big), momentum=m)
        np.testing.assert_array_equal(seg.prototype, before)
    for bad in ["0.9", None, True]:
        with pytest.raises(TypeError, match="momentum: expected a number"):
            seg.update(f, momentum=bad)


def test_superpixel_labels_beyond_int32_are_refused(rng, backbone):
    # astype(int32) wrapped 2**32 to 0, silently merging two regions.
    img = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    labels = (np.arange(48)[:, None] // 16 * 4 + np.arange(64)[None, :] // 16).astype(np.int64)
    for big, dtype in [(2**32, np.int64), (2**32 - 1, np.uint32), (-(2**31) - 1, np.int64)]:
        lab = labels.astype(dtype)
        lab[labels == 5] = big
        seg = travrs.PrototypeSegmenter(backbone, img, superpixels=lambda im, lab=lab: lab)
        with pytest.raises(ValueError, match=r"superpixels: expected labels that fit int32, got values in \["):
            seg.segment(img)


def test_ema_update_with_several_prototypes_moves_the_nearest():
    b = travrs.HandcraftedBackbone()
    P = np.eye(25, dtype=np.float32)[:2]
    seg = travrs.PrototypeSegmenter(b, P, superpixels=square_superpixels())
    f = np.zeros(25)
    f[1] = 2.0
    seg.update(f, momentum=0.5)
    np.testing.assert_allclose(seg.prototype[1, :2], [0.0, 1.5])
    np.testing.assert_array_equal(seg.prototype[0], P[0])


# ------------------------------------------------------------------ bad input


def test_reference_smaller_than_a_patch(backbone):
    with pytest.raises(ValueError, match="at least one patch"):
        travrs.PrototypeSegmenter(backbone, np.zeros((10, 40, 3), np.uint8))


def test_bad_references(backbone):
    with pytest.raises(ValueError, match="empty list"):
        travrs.PrototypeSegmenter(backbone, [])
    with pytest.raises(TypeError, match="reference"):
        travrs.PrototypeSegmenter(backbone, np.zeros((4, 4, 4), np.int64))
    with pytest.raises(ValueError, match="zero vector"):
        travrs.PrototypeSegmenter(backbone, np.zeros(25))
    with pytest.raises(ValueError, match="NaN or infinite"):
        travrs.PrototypeSegmenter(backbone, np.full(25, np.inf))
    with pytest.raises(TypeError, match=r"reference\[1\]"):
        travrs.PrototypeSegmenter(backbone, [np.zeros((32, 32, 3), np.uint8), np.zeros((32, 32, 3))])


def test_parameters_of_the_wrong_kind_are_named_not_coerced(backbone):
    ref = np.ones(25, np.float32)
    for kw in [dict(n_segments=1.5), dict(n_segments="400"), dict(eta="x"), dict(compactness="x"),
               dict(n_prototypes=True)]:
        name = next(iter(kw))
        with pytest.raises(TypeError, match=f"^{name}: expected"):
            travrs.PrototypeSegmenter(backbone, ref, **kw)
    for kw in [dict(eta=1.0), dict(n_segments=0), dict(compactness=float("nan"))]:
        name = next(iter(kw))
        with pytest.raises(ValueError, match=f"^{name}: expected"):
            travrs.PrototypeSegmenter(backbone, ref, **kw)
    for bad in (1.9, "x", None, 0):
        with pytest.raises((TypeError, ValueError), match="^patch_size: expected an integer"):
            travrs.HandcraftedBackbone(bad)


def test_image_that_does_not_match_the_backbone(rng, backbone):
    img, _ = scene(rng)

    def too_fine(image):  # more patches than pixels
        return np.ones((image.shape[0] + 1, 4, 25), np.float32)

    seg = travrs.PrototypeSegmenter(too_fine, np.ones(25, np.float32), superpixels=square_superpixels())
    with pytest.raises(ValueError, match="one pixel per patch"):
        seg.segment(img)
    seg = travrs.PrototypeSegmenter(backbone, np.ones(24, np.float32), superpixels=square_superpixels())
    with pytest.raises(ValueError, match="D = 25, but the prototype has D = 24"):
        seg.segment(img)
    seg = travrs.PrototypeSegmenter(lambda im: np.ones(10), np.ones(25, np.float32), superpixels=square_superpixels())
    with pytest.raises(ValueError, match=r"shape \(h, w, D\)"):
        seg.segment(img)
    seg = travrs.PrototypeSegmenter(backbone, np.ones(25, np.float32), superpixels=lambda im: np.zeros((3, 3), int))
    with pytest.raises(ValueError, match="superpixels: expected an integer label map"):
        seg.segment(img)
    seg = travrs.PrototypeSegmenter(backbone, np.ones(25, np.float32), superpixels=square_superpixels())
    with pytest.raises(ValueError, match="at least one patch"):
        seg.segment(img[:8])
    with pytest.raises(TypeError, match="uint8"):
        seg.segment(img.astype(np.float32))


def test_nan_or_infinite_features_from_a_model(rng, backbone):
    img, _ = scene(rng)
    for bad in (np.nan, np.inf, -np.inf):

        def broken(image, bad=bad):
            f = backbone(image)
            f[2, 3, 7] = bad
            return f

        seg = travrs.PrototypeSegmenter(broken, np.ones(25, np.float32), superpixels=square_superpixels())
        with pytest.raises(ValueError, match=r"features: 1 values are NaN or infinite \(first in patch \(2, 3\)\)"):
            seg.segment(img)
        with pytest.raises(ValueError, match="reference: 1 values are NaN or infinite"):
            travrs.PrototypeSegmenter(broken, img)


def test_constant_similarities_mean_target_absent(rng, backbone):
    blank = np.full((128, 160, 3), 90, np.uint8)  # every patch identical: no valley, no contrast
    seg = travrs.PrototypeSegmenter(backbone, reference_crop(rng), superpixels=square_superpixels())
    r = seg.segment(blank)
    assert not r.contrast and r.threshold == 1.0
    assert not r.mask.any() and (r.similarity == 0).all()
    assert np.isfinite(r.similarity).all()
    # a proper frame has contrast
    assert seg.segment(scene(rng)[0]).contrast


def test_options_are_checked(backbone):
    ref = np.ones(25, np.float32)
    for kw, msg in [
        (dict(threshold="kittler"), "threshold"),
        (dict(alignment="nearest"), "alignment"),
        (dict(weighting="area"), "weighting"),
        (dict(eta=1.0), "eta"),
        (dict(n_segments=0), "n_segments"),
        (dict(compactness=-1.0), "compactness"),
        (dict(n_prototypes=0), "n_prototypes"),
    ]:
        with pytest.raises(ValueError, match=msg):
            travrs.PrototypeSegmenter(backbone, ref, **kw)
    with pytest.raises(TypeError, match="backbone"):
        travrs.PrototypeSegmenter("dino", ref)


def test_with_an_onnx_backbone(tmp_path, rng):
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnx")
    import onnx_models as om

    b = travrs.OnnxBackbone(om.vit_model(tmp_path / "vit.onnx", registers=4))
    img, _ = scene(rng)
    seg = travrs.PrototypeSegmenter(b, img[80:], superpixels=square_superpixels(16))
    r = seg.segment(img)
    assert r.features.shape == (8, 10, 32) and seg.prototype.shape == (32,)
    assert np.isfinite(r.similarity).all() and r.mask.shape == img.shape[:2]
