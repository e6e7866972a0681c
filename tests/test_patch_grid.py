"""Pixel mask -> patch grid (TARTS §3.5.2 M_patch) and the masked mean f_new."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import travrs


def supersampled(mask, h, w):
    """Exact coverage: repeat each pixel h×w times, so that every real-valued
    cell boundary i·H/h falls on the fine grid, then average blocks."""
    H, W = mask.shape
    fine = np.repeat(np.repeat(mask, h, 0), w, 1).astype(float)
    return fine.reshape(h, H, w, W).mean(axis=(1, 3))


@pytest.mark.parametrize("H, W, h, w", [(60, 80, 7, 9), (48, 64, 30, 40), (100, 90, 13, 11), (10, 12, 20, 24), (5, 7, 5, 7)])
def test_coverage_is_exact_area_share(rng, H, W, h, w):
    m = rng.random((H, W)) < 0.4
    np.testing.assert_allclose(travrs.patch_coverage(m, (h, w)), supersampled(m, h, w), atol=1e-12)


@pytest.mark.parametrize("H, W, h, w", [(480, 640, 30, 40), (480, 640, 27, 37), (360, 480, 22, 30)])
def test_coverage_matches_cv2_area_resize(rng, H, W, h, w):
    m = rng.random((H, W)) < 0.5
    ref = cv2.resize(m.astype(np.float64), (w, h), interpolation=cv2.INTER_AREA)
    np.testing.assert_allclose(travrs.patch_coverage(m, (h, w)), ref, atol=1e-6)


def test_majority_is_strict(rng):
    m = np.zeros((4, 4), bool)
    m[:2, :2] = True  # cell (0, 0): 4/4
    m[2, 2] = m[2, 3] = True  # cell (1, 1): 2/4, exactly half
    m[0, 2] = m[0, 3] = m[1, 2] = True  # cell (0, 1): 3/4
    got = travrs.patch_mask(m, (2, 2))
    np.testing.assert_array_equal(got, [[True, True], [False, False]])
    np.testing.assert_array_equal(travrs.patch_mask(m, (2, 2), threshold=0.25), [[True, True], [False, True]])
    big = rng.random((96, 128)) < 0.5
    np.testing.assert_array_equal(travrs.patch_mask(big, (27, 37)), supersampled(big, 27, 37) > 0.5)
    # uint8 masks read as != 0
    np.testing.assert_array_equal(travrs.patch_mask(m.astype(np.uint8) * 255, (2, 2)), got)


def test_patch_grid_bad_input():
    m = np.zeros((4, 4), bool)
    with pytest.raises(ValueError, match="^grid_shape"):
        travrs.patch_coverage(m, (0, 2))
    with pytest.raises(ValueError, match="^threshold"):
        travrs.patch_mask(m, (2, 2), threshold=1.0)
    with pytest.raises(TypeError, match="^mask: expected a 2-D bool"):
        travrs.patch_mask(m.astype(float), (2, 2))
    with pytest.raises(ValueError, match="^mask: expected a 2-D bool"):
        travrs.patch_mask(np.zeros((2, 2, 2), bool), (2, 2))
    with pytest.raises(ValueError, match="^mask"):
        travrs.patch_mask(np.zeros((0, 4), bool), (2, 2))


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_masked_mean_matches_numpy(rng, dtype):
    f = rng.normal(size=(30, 40, 384)).astype(dtype)
    m = rng.random((30, 40)) < 0.3
    got = travrs.masked_mean(f, m)
    assert got.dtype == np.float32 and got.shape == (384,)
    np.testing.assert_allclose(got, f[m].astype(np.float64).mean(0), rtol=1e-6, atol=1e-6)
    # Non-contiguous input gives the same answer.
    ft = np.ascontiguousarray(f.transpose(1, 0, 2)).transpose(1, 0, 2)
    np.testing.assert_array_equal(travrs.masked_mean(ft, m), got)


def test_masked_mean_defined_results_and_errors(rng):
    f = rng.normal(size=(3, 4, 8)).astype(np.float32)
    assert travrs.masked_mean(f, np.zeros((3, 4), bool)) is None
    g = f.copy()
    g[1, 2, 5] = np.nan
    m = np.zeros((3, 4), bool)
    m[1, 2] = True
    with pytest.raises(ValueError, match=r"^features: patch \(1, 2\) holds NaN"):
        travrs.masked_mean(g, m)
    m2 = np.zeros((3, 4), bool)
    m2[0, 0] = True
    np.testing.assert_array_equal(travrs.masked_mean(g, m2), f[0, 0])  # NaN elsewhere is not read
    with pytest.raises(ValueError, match=r"^mask: expected the feature grid's shape"):
        travrs.masked_mean(f, np.zeros((30, 40), bool))
    with pytest.raises(TypeError, match="^features"):
        travrs.masked_mean(f.astype(np.int32), m)
    with pytest.raises(ValueError, match="^features"):
        travrs.masked_mean(f[0], m)
    with pytest.raises(TypeError, match="^features"):
        travrs.masked_mean([[1.0]], m)


def test_footprint_to_patches_pipeline():
    """The adapter's chain: footprint mask -> patch mask -> f_new."""
    K = np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]])
    cam = travrs.Camera(K, 640, 480)
    T = travrs.world_from_base([0, 0, 0]) @ travrs.forward_camera_mount(0.6, 0.5)
    mask, frac = travrs.project_footprint(cam, T, [[1.0, 0, 0], [2.0, 0, 0]], 0.6)
    patches = travrs.patch_mask(mask, (30, 40))
    assert 0 < patches.sum() < mask.sum()
    f = np.zeros((30, 40, 4), np.float32)
    f[patches] = [1, 2, 3, 4]
    np.testing.assert_array_equal(travrs.masked_mean(f, patches), [1, 2, 3, 4])


def test_patch_grid_finer_than_16_cells_per_pixel_is_an_error():
    # An unchecked grid_shape could ask for terabytes (the process aborted).
    m = np.ones((10, 12), bool)
    assert travrs.patch_coverage(m, (160, 192)).shape == (160, 192)  # 16 per pixel: allowed
    for grid in [(161, 4), (4, 193), (2**31, 2**31), (2**62, 4)]:
        for fn in (travrs.patch_coverage, travrs.patch_mask):
            with pytest.raises(ValueError, match=r"^grid_shape: expected at most 16 cells per mask pixel"):
                fn(m, grid)
