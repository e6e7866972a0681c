"""travrs.felzenszwalb against a NumPy reference of the same definition,
scikit-image, hand-worked cases and the label-map guarantees."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

import travrs
from travrs import metrics
from travrs.io import list_images, read_image, read_label_image

skimage_seg = pytest.importorskip("skimage.segmentation")

PAPER = dict(sigma=0.5, k=100.0, min_size=100)  # the generative model's parameters


# ----------------------------------------------------------------- reference


def _taps(sigma: float) -> list:
    r = int(math.floor(4.0 * sigma + 0.5))
    if r == 0:
        return [1.0]
    raw = [math.exp(-0.5 * (i - r) * (i - r) / (sigma * sigma)) for i in range(2 * r + 1)]
    total = sum(raw)
    return [v / total for v in raw]


def _reflect(i: int, n: int) -> int:
    m = i % (2 * n)
    return m if m < n else 2 * n - 1 - m


def _blur(plane: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian, scipy's radius and reflect border, summed tap by
    tap in float64 (the documented arithmetic, so results are bit-exact)."""
    taps = _taps(sigma)
    r = len(taps) // 2
    if r == 0:
        return plane.copy()
    h, w = plane.shape
    tmp = np.zeros_like(plane)
    for x in range(w):
        acc = np.zeros(h)
        for i, t in enumerate(taps):
            acc = acc + t * plane[:, _reflect(x + i - r, w)]
        tmp[:, x] = acc
    out = np.zeros_like(plane)
    for y in range(h):
        acc = np.zeros(w)
        for i, t in enumerate(taps):
            acc = acc + t * tmp[_reflect(y + i - r, h)]
        out[y] = acc
    return out


def reference_felzenszwalb(image, sigma=0.5, k=100.0, min_size=100, grey=False):
    """The documented algorithm, written plainly: weights quantised to
    1/65536, edges sorted by (key, id = 4 * pixel + direction), thresholds
    stored as float32, a union-find without balancing."""
    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 2:
        planes = [img]
    elif grey:
        planes = [0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]]
    else:
        planes = [img[..., c] for c in range(3)]
    planes = [_blur(p, sigma) for p in planes]
    h, w = planes[0].shape
    flat = [p.ravel() for p in planes]
    edges = []
    for y in range(h):
        for x in range(w):
            for d, (dx, dy) in enumerate([(1, 0), (-1, 1), (0, 1), (1, 1)]):
                nx, ny = x + dx, y + dy
                if not (0 <= nx < w and ny < h):
                    continue
                a, b = y * w + x, ny * w + nx
                diffs = [f[b] - f[a] for f in flat]
                if len(diffs) == 1:
                    wgt = abs(diffs[0])
                else:
                    wgt = math.sqrt(diffs[0] * diffs[0] + diffs[1] * diffs[1] + diffs[2] * diffs[2])
                edges.append((int(wgt * 65536.0 + 0.5), 4 * a + d, a, b))
    edges.sort()
    n = h * w
    parent = list(range(n))
    size = [1] * n
    kq = k * 65536.0
    thr = [float(np.float32(kq))] * n

    def root(x):
        while parent[x] != x:
            x = parent[x]
        return x

    for key, _, a, b in edges:
        ra, rb = root(a), root(b)
        if ra != rb and key <= thr[ra] and key <= thr[rb]:
            parent[rb] = ra
            size[ra] += size[rb]
            thr[ra] = float(np.float32(key + kq / size[ra]))
    for _, _, a, b in edges:
        ra, rb = root(a), root(b)
        if ra != rb and (size[ra] < min_size or size[rb] < min_size):
            parent[rb] = ra
            size[ra] += size[rb]
    roots = np.array([root(i) for i in range(n)])
    _, first, inverse = np.unique(roots, return_index=True, return_inverse=True)
    rank = np.argsort(np.argsort(first))  # number regions by first pixel
    return rank[inverse].reshape(h, w).astype(np.int32)


# ------------------------------------------------------------------ helpers


def assert_valid_label_map(labels: np.ndarray) -> int:
    """Contiguous from 0, numbered in raster order of first appearance, and
    each label one 8-connected region. Returns the number of labels."""
    assert labels.dtype == np.int32 and labels.ndim == 2
    values, first = np.unique(labels, return_index=True)
    n = len(values)
    assert values.tolist() == list(range(n))
    assert np.all(np.diff(first) > 0), "labels are not numbered in raster order"
    eight = np.ones((3, 3), bool)
    objects = ndimage.find_objects(labels + 1)
    for lab, box in enumerate(objects):
        _, parts = ndimage.label(labels[box] == lab, structure=eight)
        assert parts == 1, f"label {lab} has {parts} 8-connected parts"
    return n


def synthetic(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Smooth colour blobs, a few straight edges and noise."""
    yy, xx = np.mgrid[0:h, 0:w]
    img = np.zeros((h, w, 3))
    for _ in range(6):
        cy, cx, s = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(3, max(h, w) / 3)
        img += rng.uniform(-120, 120, 3) * np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * s * s))[..., None]
    img[xx > w * 0.6] += 60
    img += rng.normal(0, 6, img.shape)
    return np.clip(img + 128, 0, 255).astype(np.uint8)


def luma(img: np.ndarray) -> np.ndarray:
    f = img.astype(np.float64)
    return 0.299 * f[..., 0] + 0.587 * f[..., 1] + 0.114 * f[..., 2]


def skimage_labels(img: np.ndarray, grey: bool = False, **kw) -> np.ndarray:
    p = dict(PAPER, **kw)
    if grey:
        # scikit-image works on [0, 1] floats and scales k by 1/255.
        return skimage_seg.felzenszwalb(luma(img) / 255.0, scale=p["k"], sigma=p["sigma"], min_size=p["min_size"], channel_axis=None)
    return skimage_seg.felzenszwalb(img, scale=p["k"], sigma=p["sigma"], min_size=p["min_size"])


def data_images(shared_data, folder: str, count: int):
    paths = [p for p in list_images(shared_data / folder) if not p.stem.endswith(("_gt", "_labels"))]
    return paths[:count]


# ------------------------------------------------------------ hand-worked


def test_two_flat_halves_give_two_regions():
    # Columns 9 and 10 become ramps after smoothing (21.3 and 178.6 out of
    # 0/200): two thin strips k/|C| cannot absorb, that the minimum-size pass
    # joins to their cheaper neighbour; so exactly two regions, split at 10.
    img = np.zeros((20, 20, 3), np.uint8)
    img[:, 10:] = 200
    want = np.broadcast_to((np.arange(20) >= 10).astype(np.int32), (20, 20))
    np.testing.assert_array_equal(travrs.felzenszwalb(img), want)
    np.testing.assert_array_equal(travrs.felzenszwalb(img[..., 0]), want)
    np.testing.assert_array_equal(travrs.felzenszwalb(img, grey=True), want)
    # Without the minimum-size pass the two strips remain.
    labels = travrs.felzenszwalb(img, min_size=0)
    assert labels.max() == 3
    np.testing.assert_array_equal(labels[0], [0] * 9 + [1, 2] + [3] * 9)
    # Without smoothing there are no strips.
    np.testing.assert_array_equal(travrs.felzenszwalb(img, sigma=0, min_size=0), want)


def test_large_k_merges_everything(rng):
    img = synthetic(rng, 30, 40)
    assert np.all(travrs.felzenszwalb(img, k=1e12, min_size=0) == 0)
    flat = np.full((12, 9, 3), 77, np.uint8)
    assert np.all(travrs.felzenszwalb(flat, k=1e-9, min_size=0) == 0)


def test_tiny_k_without_smoothing_separates_every_grey_level():
    # k -> 0: only zero-weight edges merge, so regions are the 8-connected
    # components of equal value (scipy.ndimage.label, an independent count).
    img = np.array([[0, 0, 5, 5], [0, 9, 5, 0], [9, 9, 0, 0]], np.uint8)
    labels = travrs.felzenszwalb(img, sigma=0, k=1e-9, min_size=0)
    n = 0
    for v in np.unique(img):
        n += ndimage.label(img == v, structure=np.ones((3, 3)))[1]
    assert labels.max() + 1 == n
    assert_valid_label_map(labels)


@pytest.mark.parametrize(
    "shape,sigma,k,min_size,grey",
    [
        ((17, 23, 3), 0.5, 100.0, 20, False),
        ((14, 19, 3), 0.8, 300.0, 10, False),
        ((9, 31, 3), 0.0, 30.0, 4, False),
        ((16, 12), 1.2, 80.0, 8, False),
        ((15, 20, 3), 0.5, 60.0, 12, True),
        ((1, 25, 3), 0.5, 50.0, 3, False),
        ((22, 1), 0.5, 50.0, 3, False),
    ],
)
def test_matches_numpy_reference_exactly(rng, shape, sigma, k, min_size, grey):
    img = synthetic(rng, shape[0], shape[1])
    if len(shape) == 2:
        img = img[..., 0].copy()
    got = travrs.felzenszwalb(img, sigma=sigma, k=k, min_size=min_size, grey=grey)
    want = reference_felzenszwalb(img, sigma=sigma, k=k, min_size=min_size, grey=grey)
    np.testing.assert_array_equal(got, want)


# ------------------------------------------------------- label-map guarantees


def test_labels_are_contiguous_connected_and_large_enough(shared_data, rng):
    images = [read_image(p) for p in data_images(shared_data, "static-traversability", 6)]
    images.append(synthetic(rng, 97, 131))
    for img in images:
        for min_size in (0, 30, 100, 400):
            labels = travrs.felzenszwalb(img, min_size=min_size)
            n = assert_valid_label_map(labels)
            sizes = np.bincount(labels.ravel())
            assert len(sizes) == n
            if n > 1:
                assert sizes.min() >= min_size


def test_image_smaller_than_min_size_is_one_region(rng):
    img = synthetic(rng, 7, 9)
    assert np.all(travrs.felzenszwalb(img, min_size=64) == 0)
    assert travrs.felzenszwalb(img, min_size=63, k=1.0).max() >= 0
    one = travrs.felzenszwalb(np.zeros((1, 1, 3), np.uint8))
    assert one.shape == (1, 1) and one[0, 0] == 0


def test_min_size_zero_and_one_are_the_same(rng):
    img = synthetic(rng, 40, 50)
    np.testing.assert_array_equal(travrs.felzenszwalb(img, min_size=0), travrs.felzenszwalb(img, min_size=1))


def test_same_labels_whatever_the_thread_count(rng):
    img = synthetic(rng, 1030, 1024)  # over a megapixel: every parallel step runs
    try:
        travrs.set_num_threads(1)
        want = travrs.felzenszwalb(img)
        for n in (2, 3, 4):
            travrs.set_num_threads(n)
            np.testing.assert_array_equal(travrs.felzenszwalb(img), want)
    finally:
        travrs.set_num_threads(0)
    np.testing.assert_array_equal(travrs.felzenszwalb(img), want)


def test_repeated_calls_reuse_nothing_stale(rng):
    # The binding keeps per-thread buffers: alternate sizes and parameters.
    a, b = synthetic(rng, 120, 160), synthetic(rng, 61, 45)
    ra, rb = travrs.felzenszwalb(a), travrs.felzenszwalb(b, k=40.0)
    for _ in range(2):
        np.testing.assert_array_equal(travrs.felzenszwalb(a), ra)
        np.testing.assert_array_equal(travrs.felzenszwalb(b, k=40.0), rb)


def test_layouts_give_the_same_result(rng):
    img = synthetic(rng, 50, 70)
    want = travrs.felzenszwalb(np.ascontiguousarray(img[:, ::-1]))
    np.testing.assert_array_equal(travrs.felzenszwalb(img[:, ::-1]), want)
    fortran = np.asfortranarray(img)
    np.testing.assert_array_equal(travrs.felzenszwalb(fortran), travrs.felzenszwalb(img))
    ro = img.copy()
    ro.flags.writeable = False
    np.testing.assert_array_equal(travrs.felzenszwalb(ro), travrs.felzenszwalb(img))
    out = travrs.felzenszwalb(img)
    assert out.shape == img.shape[:2] and out.dtype == np.int32 and out.flags.c_contiguous


def test_grey_option_segments_the_luma(rng):
    img = synthetic(rng, 60, 80)
    equal = np.repeat(img[..., :1], 3, axis=2)  # R = G = B: luma is that value
    np.testing.assert_array_equal(travrs.felzenszwalb(equal, grey=True), travrs.felzenszwalb(img[..., 0]))
    np.testing.assert_array_equal(travrs.felzenszwalb(img[..., :1]), travrs.felzenszwalb(img[..., 0]))
    assert not np.array_equal(travrs.felzenszwalb(img, grey=True), travrs.felzenszwalb(img))


# ------------------------------------------------------------ scikit-image


def _ari_against_skimage(images, grey=False):
    return np.array([metrics.adjusted_rand_index(travrs.felzenszwalb(im, grey=grey, **PAPER), skimage_labels(im, grey)) for im in images])


def test_agrees_with_skimage_on_real_images(shared_data):
    # Same algorithm, smoothing and float64 weights. What remains different
    # (docs/felzenszwalb.md): weights are rounded to 1/65536 of a grey level
    # for the bucket sort, exact ties are broken by edge index rather than by
    # numpy's unstable argsort, and w = threshold merges. Near-ties decide
    # merges and a merge decided differently cascades, but in colour none of
    # these changes one on these images (every ARI is 1.000; we allow 0.99).
    # In grey mode luma differences tie within 1/65536 far more often: on one
    # CamVid frame of the first four (0001TP_007770) a flipped merge gives
    # ARI 0.94; the other frames and all 50 static images give 1.000.
    static = [read_image(p) for p in data_images(shared_data, "static-traversability", 50)]
    camvid = [read_image(p) for p in data_images(shared_data, "camvid", 4)]
    for images in (static, camvid):
        ari = _ari_against_skimage(images)
        assert ari.min() >= 0.99 and ari.mean() >= 0.999, ari
    assert _ari_against_skimage(static, grey=True).min() >= 0.99
    ari = _ari_against_skimage(camvid, grey=True)
    assert ari.min() >= 0.9 and np.median(ari) >= 0.999, ari


def test_agrees_with_skimage_on_synthetic_images(rng):
    images = [synthetic(rng, h, w) for h, w in [(120, 160), (90, 200), (200, 150)]]
    ari = _ari_against_skimage(images)
    assert ari.min() >= 0.99, ari


def test_boundary_quality_matches_skimage(shared_data):
    # Boundary recall within 2 px and undersegmentation error against the
    # connected regions of the ground truth: travrs vs scikit-image.
    ours, theirs = [], []
    for folder, suffix, n in (("static-traversability", "_gt", 20), ("camvid", "_labels", 2)):
        for p in data_images(shared_data, folder, n):
            img = read_image(p)
            gt = metrics.connected_segments(read_label_image(p.with_name(p.stem + suffix + ".png")))
            for out, labels in ((ours, travrs.felzenszwalb(img, **PAPER)), (theirs, skimage_labels(img))):
                out.append((metrics.boundary_recall(labels, gt, 2), metrics.undersegmentation_error(labels, gt)))
    (br, ue), (br_sk, ue_sk) = np.mean(ours, axis=0), np.mean(theirs, axis=0)
    assert br >= br_sk - 0.01 and ue <= ue_sk + 0.005, (br, br_sk, ue, ue_sk)
    assert br > 0.5  # superpixels follow most ground-truth boundaries


# --------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "image",
    [np.zeros((4, 4, 3), np.float32), np.zeros((4, 4), np.int64), np.zeros((4, 4, 3), np.uint16), [[0, 1], [2, 3]], None],
)
def test_wrong_dtype_is_a_type_error(image):
    with pytest.raises(TypeError, match="image: expected a uint8 array"):
        travrs.felzenszwalb(image)


@pytest.mark.parametrize(
    "shape",
    [(5,), (2, 3, 4, 1), (4, 4, 2), (4, 4, 4)],
)
def test_wrong_shape_is_a_value_error(shape):
    with pytest.raises(ValueError, match="image: expected a uint8 array of shape"):
        travrs.felzenszwalb(np.zeros(shape, np.uint8))


@pytest.mark.parametrize("shape", [(0, 5, 3), (5, 0, 3), (0, 0)])
def test_empty_image_is_a_value_error(shape):
    with pytest.raises(ValueError, match="image: expected a non-empty image"):
        travrs.felzenszwalb(np.zeros(shape, np.uint8))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(sigma=-0.1), r"sigma: expected a finite number in \[0, 100\], got -0.1"),
        (dict(sigma=float("nan")), "sigma: expected a finite number"),
        (dict(sigma=float("inf")), "sigma: expected a finite number"),
        (dict(sigma=100.5), "sigma: expected a finite number"),
        (dict(k=0.0), "k: expected a finite number > 0, got 0"),
        (dict(k=-5.0), "k: expected a finite number > 0"),
        (dict(k=float("nan")), "k: expected a finite number > 0"),
        (dict(k=float("inf")), "k: expected a finite number > 0"),
        (dict(min_size=-1), r"min_size: expected an integer in \[0, 2\*\*63\), got -1"),
        (dict(min_size=2**70), r"min_size: expected an integer in \[0, 2\*\*63\)"),
    ],
)
def test_bad_parameters_are_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        travrs.felzenszwalb(np.zeros((4, 4, 3), np.uint8), **kwargs)


def test_non_integer_min_size_is_a_type_error():
    with pytest.raises(TypeError):
        travrs.felzenszwalb(np.zeros((4, 4, 3), np.uint8), min_size=2.5)


def test_sigma_zero_means_no_smoothing(rng):
    img = synthetic(rng, 20, 30)
    np.testing.assert_array_equal(
        travrs.felzenszwalb(img, sigma=0.0, min_size=5), reference_felzenszwalb(img, sigma=0.0, min_size=5)
    )
    # A radius floor(4 sigma + 0.5) of 0 is the same as no smoothing.
    np.testing.assert_array_equal(travrs.felzenszwalb(img, sigma=0.1), travrs.felzenszwalb(img, sigma=0.0))
