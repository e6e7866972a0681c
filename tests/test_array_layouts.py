"""Arguments in any memory layout give the answer of their C-ordered copy:
a Fortran-ordered array is contiguous too, but not row-major, and was once
read as if it were."""

from __future__ import annotations

import numpy as np

import travrs
from travrs import _core


def test_fortran_ordered_image(rng):
    img = rng.integers(0, 256, (40, 56, 3), dtype=np.uint8)
    f_img = np.asfortranarray(img)
    assert f_img.flags.f_contiguous and not f_img.flags.c_contiguous
    np.testing.assert_array_equal(_core.handcrafted_features(f_img, 2, 3), _core.handcrafted_features(img, 2, 3))


def test_fortran_ordered_mask(rng):
    mask = rng.random((30, 45)) < 0.4
    got = travrs.patch_coverage(np.asfortranarray(mask), (4, 5))
    np.testing.assert_array_equal(got, travrs.patch_coverage(mask, (4, 5)))
