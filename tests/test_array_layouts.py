"""Array arguments read in any memory layout (crates/trav-py/src/arrays.rs).

A Fortran-ordered array is contiguous too, and rust-numpy's ``as_slice``
accepts it: read in place, its memory order would be taken for row-major.
The helpers copy anything that is not C-contiguous; these tests pin that.
"""

from __future__ import annotations

import numpy as np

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
