"""Array arguments read in any memory layout (crates/trav-py/src/arrays.rs).

A Fortran-ordered array is contiguous too, and rust-numpy's ``as_slice``
accepts it: read in place, its memory order would be taken for row-major.
The helpers copy anything that is not C-contiguous; these tests pin that.
"""

from __future__ import annotations

import numpy as np
import pytest

import travrs
from travrs import _core


def test_fortran_ordered_image_is_read_row_major(rng):
    img = rng.integers(0, 256, (23, 31, 3), dtype=np.uint8)
    np.testing.assert_array_equal(travrs.felzenszwalb(np.asfortranarray(img)), travrs.felzenszwalb(img))
    grey = np.ascontiguousarray(img[..., 0])
    np.testing.assert_array_equal(travrs.felzenszwalb(np.asfortranarray(grey)), travrs.felzenszwalb(grey))


def test_fortran_ordered_mask_is_read_row_major(rng):
    features = rng.normal(size=(3, 5, 2)).astype(np.float32)
    mask = np.zeros((3, 5), bool)
    mask[0, 1] = mask[2, 3] = True
    want = features[mask].astype(np.float64).mean(axis=0)
    for m in (mask, np.asfortranarray(mask), mask.astype(np.uint8)):
        np.testing.assert_allclose(travrs.masked_mean(features, m), want, rtol=1e-6)


def test_fortran_ordered_image_in_the_prototype_kernels(rng):
    img = rng.integers(0, 256, (40, 56, 3), dtype=np.uint8)
    f_img = np.asfortranarray(img)
    assert f_img.flags.f_contiguous and not f_img.flags.c_contiguous
    np.testing.assert_array_equal(_core.handcrafted_features(f_img, 2, 3), _core.handcrafted_features(img, 2, 3))


def test_fortran_ordered_mask_in_patch_coverage(rng):
    mask = rng.random((30, 45)) < 0.4
    got = travrs.patch_coverage(np.asfortranarray(mask), (4, 5))
    np.testing.assert_array_equal(got, travrs.patch_coverage(mask, (4, 5)))


def test_fortran_ordered_labels_are_read_row_major(rng):
    # int32 labels were read in place in memory order when Fortran-ordered.
    labels = rng.integers(0, 7, (12, 17)).astype(np.int32)
    values = rng.normal(size=7)
    f_labels = np.asfortranarray(labels)
    assert f_labels.flags.f_contiguous and not f_labels.flags.c_contiguous
    np.testing.assert_array_equal(travrs.paint_superpixels(f_labels, values), values[labels])
    img = rng.integers(0, 256, (12, 17, 3), dtype=np.uint8)
    window = (4, 8, 6, 3)
    np.testing.assert_array_equal(
        travrs.traversability_cues(img, f_labels, window), travrs.traversability_cues(img, labels, window)
    )
    got, want = travrs.superpixel_histograms(img, f_labels, window), travrs.superpixel_histograms(img, labels, window)
    assert got.keys() == want.keys()
    for key, w in want.items():
        if isinstance(w, dict):  # histograms by descriptor
            assert got[key].keys() == w.keys()
            for d in w:
                np.testing.assert_array_equal(got[key][d], w[d], err_msg=f"{key}[{d}]")
        else:
            np.testing.assert_array_equal(np.asarray(got[key]), np.asarray(w), err_msg=key)


def test_generative_segmenter_reads_labels_in_any_layout(rng):
    img = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    labels = (np.arange(48)[:, None] // 12 * 4 + np.arange(64)[None, :] // 16).astype(np.int32)
    seg = travrs.GenerativeSegmenter()
    want = seg.segment(img, labels)
    # A transposed int8 view: Fortran-ordered after astype(int32).
    views = [np.asfortranarray(labels), np.ascontiguousarray(labels.T.astype(np.int8)).T, labels[:, ::-1][:, ::-1]]
    for view in views:
        got = seg.segment(img, view)
        np.testing.assert_array_equal(got.probability, want.probability)
        np.testing.assert_array_equal(got.mask, want.mask)
        np.testing.assert_array_equal(got.labels, labels)
        assert got.labels.dtype == np.int32


def test_fortran_ordered_features_in_masked_mean(rng):
    mask = rng.random((4, 6)) < 0.5
    for dtype in (np.float16, np.float32, np.float64):
        features = rng.normal(size=(4, 6, 3)).astype(dtype)
        want = features[mask].astype(np.float64).mean(axis=0)
        for f in (np.asfortranarray(features), features.transpose(1, 0, 2).copy().transpose(1, 0, 2)):
            assert not f.flags.c_contiguous
            np.testing.assert_allclose(travrs.masked_mean(f, mask), want, rtol=1e-3 if dtype == np.float16 else 1e-6)


def _unaligned(a):
    """A C-contiguous copy of ``a`` whose elements sit one byte off their
    alignment, as ``numpy.frombuffer(buf, offset=1)`` or packed records give."""
    buf = np.zeros(a.nbytes + 1, np.uint8)
    v = buf[1:].view(a.dtype).reshape(a.shape)
    v[...] = a
    assert v.flags.c_contiguous and (not v.flags.aligned or a.dtype.alignment == 1)
    return v


def test_unaligned_arrays_are_copied_not_read_as_empty(rng):
    """rust-numpy's as_slice refuses an unaligned array; the bindings took
    the refusal for an empty array ("expected 2080 labels, got 0 values")."""
    img = rng.integers(0, 256, (40, 52, 3), dtype=np.uint8)
    labels = (np.arange(40)[:, None] // 10 * 4 + np.arange(52)[None, :] // 13).astype(np.int32)
    window = (13, 30, 20, 8)
    ul = _unaligned(labels)
    np.testing.assert_array_equal(travrs.traversability_cues(img, ul, window), travrs.traversability_cues(img, labels, window))
    hist, want = travrs.superpixel_histograms(img, ul, window), travrs.superpixel_histograms(img, labels, window)
    np.testing.assert_array_equal(hist["sizes"], want["sizes"])
    values = rng.normal(size=16)
    np.testing.assert_array_equal(travrs.paint_superpixels(ul, _unaligned(values)), values[labels])
    for wide in (labels.astype(np.int64), labels.astype(np.uint16)):
        np.testing.assert_array_equal(travrs.paint_superpixels(_unaligned(wide), values), values[labels])
    seg = travrs.GenerativeSegmenter()
    np.testing.assert_array_equal(seg.segment(img, ul).probability, seg.segment(img, labels).probability)
    cues, sizes, rows = travrs.traversability_cues(img, labels, window), want["sizes"], want["rows"]
    got = travrs.fit_generative_model(_unaligned(cues), _unaligned(np.asarray(sizes, np.float64)), rows, 40)
    ref = travrs.fit_generative_model(cues, sizes, rows, 40)
    np.testing.assert_array_equal(got["log_ratio"], ref["log_ratio"])

    features = rng.normal(size=(5, 7, 25)).astype(np.float32)
    protos = rng.normal(size=(2, 25)).astype(np.float32)
    a, b = _core.match_superpixels(_unaligned(labels), _unaligned(features), _unaligned(protos)), _core.match_superpixels(
        labels, features, protos)
    np.testing.assert_array_equal(a["scores"], b["scores"])
    np.testing.assert_array_equal(_core.superpixel_features(ul, _unaligned(features)), _core.superpixel_features(labels, features))
    np.testing.assert_array_equal(_core.reference_prototypes([_unaligned(features)]), _core.reference_prototypes([features]))
    mask = rng.random((5, 7)) < 0.5
    for dtype in (np.float16, np.float32, np.float64):
        f = features.astype(dtype)
        np.testing.assert_array_equal(travrs.masked_mean(_unaligned(f), mask), travrs.masked_mean(f, mask))
    seg = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(), _unaligned(protos[:1]))
    np.testing.assert_array_equal(seg.segment(img).mask, travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(), protos[:1]).segment(img).mask)


def test_masked_mean_beyond_float32_is_an_error():
    # A float64 mean of 1e39 came back as float32 inf.
    with pytest.raises(ValueError, match="features: the mean under the mask exceeds float32's range"):
        travrs.masked_mean(np.full((5, 7, 4), 1e39), np.ones((5, 7), bool))
