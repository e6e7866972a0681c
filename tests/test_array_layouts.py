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
