"""Descriptors (Table 1) and the G-statistic of the generative model, each
against a short NumPy reference of the same definition (written here, with
OpenCV / scikit-image for the colour conversions and the Scharr filter)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage.color import rgb2lab

import travrs
from travrs.io import read_image

CUES = travrs.CUES
BINS = {"hue": 32, "saturation": 32, "illumination": 32, "gradient_magnitude": 32, "gradient_orientation": 9, "lbp": 32}
SKIP = 255


# ----------------------------------------------------------------------------
# NumPy reference of the per-pixel bins
# ----------------------------------------------------------------------------


def ref_saturation(img: np.ndarray) -> np.ndarray:
    x = img.astype(np.float64)
    v = x.max(-1)
    d = v - x.min(-1)
    return np.where(v > 0, np.floor(255.0 * d / np.maximum(v, 1) + 0.5), 0).astype(np.int64)


def ref_luma(img: np.ndarray) -> np.ndarray:
    """round(0.299 R + 0.587 G + 0.114 B), halves up."""
    x = img.astype(np.int64)
    return np.floor((299 * x[..., 0] + 587 * x[..., 1] + 114 * x[..., 2]) / 1000.0 + 0.5).astype(np.int64)


def ref_hue_degrees(img: np.ndarray) -> np.ndarray:
    """Hexcone hue in degrees (NaN for grey pixels)."""
    x = img.astype(np.float64)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    v = x.max(-1)
    d = v - x.min(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.where(v == r, ((g - b) / d) % 6.0, np.where(v == g, 2.0 + (b - r) / d, 4.0 + (r - g) / d))
    return np.where(d > 0, 60.0 * h, np.nan)


def ref_bins(img: np.ndarray):
    """Reference bins and, per cue, a mask of pixels that lie so close to a
    bin edge that float rounding may legitimately move them."""
    s = ref_saturation(img)
    v = img.max(-1).astype(np.int64)
    out, unsure = {}, {}

    hue = ref_hue_degrees(img)
    counted = (s >= 5) & (v >= 10) & ~np.isnan(hue)
    q = np.where(counted, hue / (360.0 / 32.0), 0.0)
    out["hue"] = np.where(counted, np.floor(q), SKIP).astype(np.int64)
    unsure["hue"] = counted & (np.abs(q - np.round(q)) < 1e-9)

    out["saturation"] = s // 8
    unsure["saturation"] = np.zeros(s.shape, bool)

    x = img.astype(np.float64)
    r, g, b = x[..., 0], x[..., 1], x[..., 2]
    cb = 128.0 - 0.168736 * r - 0.331264 * g + 0.5 * b
    cr = 128.0 + 0.5 * r - 0.418688 * g - 0.081312 * b
    a = rgb2lab(img)[..., 1]
    a = np.where((img[..., 0] == img[..., 1]) & (img[..., 1] == img[..., 2]), 0.0, a)
    ii = (cb + cr + 2.0 * (a + 128.0)) / 4.0
    lo, hi = ii.min(), ii.max()
    t = 32.0 * (ii - lo) / (hi - lo) if hi > lo else np.zeros_like(ii)
    out["illumination"] = np.minimum(np.floor(t), 31).astype(np.int64)
    # a* of travrs uses a fast cube root (agrees to ~1e-4): allow pixels
    # within 2e-3 of a bin edge to fall either side.
    unsure["illumination"] = np.abs(t - np.round(t)) < 2e-3

    s8 = s.astype(np.float32)
    gx = cv2.Scharr(s8, cv2.CV_32F, 1, 0, borderType=cv2.BORDER_REPLICATE).astype(np.int64)
    gy = cv2.Scharr(s8, cv2.CV_32F, 0, 1, borderType=cv2.BORDER_REPLICATE).astype(np.int64)
    mag = np.abs(gx) + np.abs(gy)
    lo, hi = mag.min(), mag.max()
    out["gradient_magnitude"] = np.minimum(32 * (mag - lo) // (hi - lo), 31) if hi > lo else np.zeros_like(mag)
    unsure["gradient_magnitude"] = np.zeros(s.shape, bool)

    theta = np.degrees(np.arctan2(gy, gx)) % 360.0
    out["gradient_orientation"] = np.where(mag > 0, np.minimum(theta // 40.0, 8), SKIP).astype(np.int64)
    unsure["gradient_orientation"] = np.zeros(s.shape, bool)

    luma = ref_luma(img)
    p = np.pad(luma, 1, mode="edge")
    h, w = luma.shape
    code = np.zeros_like(luma)
    # top-left, top, top-right, right, bottom-right, bottom, bottom-left, left
    for k, (dy, dx) in enumerate([(-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1)]):
        nb = p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        code |= (luma >= nb).astype(np.int64) << k
    out["lbp"] = code >> 3
    unsure["lbp"] = np.zeros(s.shape, bool)
    return out, unsure


def ref_histograms(bins: dict, labels: np.ndarray, n: int):
    """L1-normalised per-label histograms from per-pixel bins: 255 skipped
    (for orientation: spread as 1/9 over every bin), negative labels skipped,
    empty histograms uniform."""
    out = {}
    lab = labels.ravel()
    for cue in CUES:
        nb = BINS[cue]
        b = bins[cue].ravel().astype(np.int64)
        keep = (b != SKIP) & (lab >= 0)
        h = np.bincount(lab[keep] * nb + b[keep], minlength=n * nb).reshape(n, nb).astype(np.float64)
        if cue == "gradient_orientation":
            flat = np.bincount(lab[(b == SKIP) & (lab >= 0)], minlength=n).astype(np.float64)
            h += flat[:, None] / nb
        tot = h.sum(1, keepdims=True)
        out[cue] = np.where(tot > 0, h / np.maximum(tot, 1e-300), 1.0 / nb)
    return out


def ref_g(s: np.ndarray, m: np.ndarray, floor: float = 1e-6) -> np.ndarray:
    m = np.maximum(m, floor)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(s > 0, s * np.log(s / m), 0.0)
    return np.maximum(2.0 * t.sum(-1), 0.0)


# ----------------------------------------------------------------------------
# Images
# ----------------------------------------------------------------------------


def noise_image(rng, h=45, w=61):
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


def smooth_image(rng, h=60, w=80):
    """Blurred noise with a few grey and dark patches (hue undefined there)."""
    img = cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3), dtype=np.uint8), (0, 0), 2.0)
    img[5:15, 5:25] = 128
    img[20:30, 40:60] = rng.integers(0, 9, (10, 20, 1), dtype=np.uint8)
    return img


def real_image(shared_data):
    return read_image(shared_data / "static-traversability" / "000.png")


IMAGES = ["noise", "smooth"]


def make(kind, rng):
    return noise_image(rng) if kind == "noise" else smooth_image(rng)


# ----------------------------------------------------------------------------
# Per-pixel bins
# ----------------------------------------------------------------------------


def check_bins(img):
    got = travrs.descriptor_bins(img)
    ref, unsure = ref_bins(img)
    assert set(got) == set(CUES)
    for cue in CUES:
        g = got[cue].astype(np.int64)
        assert g.shape == img.shape[:2] and got[cue].dtype == np.uint8
        bad = (g != ref[cue]) & ~unsure[cue]
        assert not bad.any(), f"{cue}: {bad.sum()} pixels differ, e.g. {np.argwhere(bad)[:3].tolist()}"
        # where the reference is unsure the bin may move by one at most
        assert np.all(np.abs(g - ref[cue])[unsure[cue]] <= 1), cue
    return got


@pytest.mark.parametrize("kind", IMAGES)
def test_bins_match_numpy_reference(kind, rng):
    check_bins(make(kind, rng))


def test_bins_on_a_real_image(shared_data):
    got = check_bins(real_image(shared_data))
    # The real image exercises every bin range: hue is defined almost everywhere.
    assert (got["hue"] != SKIP).mean() > 0.5


def test_saturation_is_opencv_saturation(rng):
    img = noise_image(rng, 50, 50)
    s_cv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)[..., 1].astype(int)
    assert np.abs(ref_saturation(img) - s_cv).max() <= 1
    got = travrs.descriptor_bins(img)["saturation"].astype(int)
    assert np.abs(got - (s_cv >> 3)).max() <= 1


def test_luma_is_opencv_grey(rng):
    img = noise_image(rng, 64, 64)
    assert np.abs(ref_luma(img) - cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(int)).max() <= 1


def test_hue_bins_by_hand():
    # pure red (0°), yellow (60°), green (120°), cyan (180°), blue (240°), magenta (300°)
    img = np.array([[[255, 0, 0], [255, 255, 0], [0, 255, 0], [0, 255, 255], [0, 0, 255], [255, 0, 255]]], np.uint8)
    img = np.repeat(img, 8, axis=0)
    h = travrs.descriptor_bins(img)["hue"][0]
    assert h.tolist() == [0, 5, 10, 16, 21, 26]  # floor(deg / 11.25)
    grey = np.full((8, 6, 3), 200, np.uint8)
    assert (travrs.descriptor_bins(grey)["hue"] == SKIP).all()
    dark = np.zeros((8, 6, 3), np.uint8)
    dark[..., 0] = 9  # saturated but V < 10: not counted
    assert (travrs.descriptor_bins(dark)["hue"] == SKIP).all()
    # The rule is S >= 5 and V >= 10, both inclusive: V = 10 (S = 255) and
    # S = round(255·5/255) = 5 count (red: bin 0); S = 4 does not.
    edge = np.array([[[10, 0, 0], [255, 250, 250], [255, 251, 251], [9, 0, 0]]], np.uint8).repeat(8, axis=0)
    assert travrs.descriptor_bins(edge)["saturation"][0].tolist() == [255 >> 3, 0, 0, 255 >> 3]
    assert travrs.descriptor_bins(edge)["hue"][0].tolist() == [0, 0, SKIP, SKIP]


def test_lbp_bits_by_hand():
    # A bright centre pixel is >= every neighbour: code 255 -> bin 31; a dark
    # centre below all neighbours: code 0 -> bin 0. A centre brighter only
    # than its right neighbour (bit 3) gets code 8 -> bin 1.
    luma = np.full((3, 3), 100, np.uint8)
    luma[1, 1] = 200
    assert travrs.descriptor_bins(luma)["lbp"][1, 1] == 31
    luma[1, 1] = 10
    assert travrs.descriptor_bins(luma)["lbp"][1, 1] == 0
    luma = np.full((3, 3), 100, np.uint8)
    luma[1, 1] = 50
    luma[1, 2] = 40
    assert travrs.descriptor_bins(luma)["lbp"][1, 1] == 1


def test_flat_pixels_spread_over_orientation_bins():
    """A superpixel with no gradient has the uniform orientation histogram;
    one edge pixel among flat ones moves it only slightly."""
    img = np.full((20, 30, 3), 90, np.uint8)
    labels = np.zeros((20, 30), np.int32)
    got = travrs.superpixel_histograms(img, labels)
    np.testing.assert_allclose(got["superpixels"]["gradient_orientation"][0], np.full(9, 1 / 9))
    assert travrs.traversability_cues(img, labels)[0, 4] == pytest.approx(0.0, abs=1e-12)
    img[10, 15] = 200
    h = travrs.superpixel_histograms(img, labels)["superpixels"]["gradient_orientation"][0]
    assert np.abs(h - 1 / 9).max() < 0.05


def test_grey_input_is_read_as_rgb(rng):
    g = rng.integers(0, 256, (20, 30), dtype=np.uint8)
    a = travrs.descriptor_bins(g)
    b = travrs.descriptor_bins(np.repeat(g[..., None], 3, axis=2))
    for cue in CUES:
        np.testing.assert_array_equal(a[cue], b[cue])
    assert (a["hue"] == SKIP).all() and (a["saturation"] == 0).all() and (a["illumination"] == 0).all()


# ----------------------------------------------------------------------------
# Histograms
# ----------------------------------------------------------------------------


def random_labels(rng, shape, n):
    lab = rng.integers(0, n, shape).astype(np.int32)
    lab[rng.random(shape) < 0.05] = -1  # pixels of no superpixel
    return lab


@pytest.mark.parametrize("kind", IMAGES)
def test_histograms_match_numpy_reference(kind, rng):
    img = make(kind, rng)
    h, w = img.shape[:2]
    labels = random_labels(rng, (h, w), 17)
    labels[labels == 5] = -1  # an empty superpixel inside the range
    got = travrs.superpixel_histograms(img, labels)
    bins = travrs.descriptor_bins(img)
    n = labels.max() + 1
    ref = ref_histograms(bins, labels, n)
    for cue in CUES:
        np.testing.assert_allclose(got["superpixels"][cue], ref[cue], rtol=0, atol=1e-14)
        np.testing.assert_allclose(got["superpixels"][cue].sum(1), 1.0, atol=1e-12)
    assert np.all(got["superpixels"]["lbp"][5] == 1 / 32)  # empty -> uniform
    np.testing.assert_array_equal(got["sizes"], np.bincount(labels[labels >= 0], minlength=n))
    rows_from_bottom = np.broadcast_to((h - 1 - np.arange(h))[:, None], (h, w))
    sizes = np.maximum(got["sizes"], 1)
    ref_rows = np.bincount(labels[labels >= 0], weights=rows_from_bottom[labels >= 0], minlength=n) / sizes
    np.testing.assert_allclose(got["rows"], ref_rows, rtol=1e-12)
    # the safe window: the paper's rectangle, counted directly
    x, y, ww, hh = travrs.paper_safe_window(h, w)
    assert got["safe_window"] == (x, y, ww, hh)
    win = {c: bins[c][y : y + hh, x : x + ww] for c in CUES}
    ref_w = ref_histograms(win, np.zeros((hh, ww), np.int64), 1)
    for cue in CUES:
        np.testing.assert_allclose(got["window"][cue], ref_w[cue][0], atol=1e-14)
    inside = labels[y : y + hh, x : x + ww]
    np.testing.assert_array_equal(got["window_overlap"], np.bincount(inside[inside >= 0], minlength=n))


def test_histograms_with_a_custom_window(rng):
    img = smooth_image(rng)
    labels = random_labels(rng, img.shape[:2], 6)
    got = travrs.superpixel_histograms(img, labels, safe_window=(0, 0, 10, 4))
    bins = travrs.descriptor_bins(img)
    ref_w = ref_histograms({c: bins[c][:4, :10] for c in CUES}, np.zeros((4, 10), np.int64), 1)
    for cue in CUES:
        np.testing.assert_allclose(got["window"][cue], ref_w[cue][0], atol=1e-14)


def test_histograms_on_reference_bins_are_close(shared_data, rng):
    """From the reference's own bins: the histograms differ only by the few
    pixels the reference marks as sitting on a bin edge."""
    img = real_image(shared_data)
    labels = random_labels(rng, img.shape[:2], 30)
    got = travrs.superpixel_histograms(img, labels)
    ref_b, unsure = ref_bins(img)
    ref = ref_histograms(ref_b, labels, labels.max() + 1)
    for cue in CUES:
        moved = np.bincount(labels[unsure[cue] & (labels >= 0)], minlength=labels.max() + 1)
        counted = np.maximum(np.bincount(labels[(ref_b[cue] != SKIP) & (labels >= 0)], minlength=labels.max() + 1), 1)
        l1 = np.abs(got["superpixels"][cue] - ref[cue]).sum(1)
        assert np.all(l1 <= 2 * moved / counted + 1e-12), cue


# ----------------------------------------------------------------------------
# G-statistic and cues
# ----------------------------------------------------------------------------


def random_hist(rng, shape, bins, sparsity=0.3):
    h = rng.random(shape + (bins,))
    h[rng.random(h.shape) < sparsity] = 0.0
    h[..., 0] += 1e-3
    return h / h.sum(-1, keepdims=True)


def test_g_statistic_matches_reference(rng):
    s = random_hist(rng, (40,), 32)
    m = random_hist(rng, (), 32, sparsity=0.5)
    np.testing.assert_allclose(travrs.g_statistic(s, m), ref_g(s, m), rtol=1e-12, atol=1e-14)
    m2 = random_hist(rng, (40,), 32)
    np.testing.assert_allclose(travrs.g_statistic(s, m2, floor=1e-3), ref_g(s, m2, 1e-3), rtol=1e-12, atol=1e-14)
    assert isinstance(travrs.g_statistic(s[0], m), float)
    assert travrs.g_statistic(s[0], m) == pytest.approx(ref_g(s[0], m))
    # by hand: s = (1, 0) against m = (½, ½) is 2 ln 2; disjoint is 2 ln(1/floor)
    assert travrs.g_statistic([1.0, 0.0], [0.5, 0.5]) == pytest.approx(2 * np.log(2))
    assert travrs.g_statistic([1.0, 0.0], [0.0, 1.0]) == pytest.approx(2 * np.log(1e6))
    assert travrs.g_statistic([0.5, 0.5], [0.5, 0.5]) == 0.0


@pytest.mark.parametrize("kind", IMAGES)
def test_cues_are_g_of_the_histograms(kind, rng):
    img = make(kind, rng)
    labels = random_labels(rng, img.shape[:2], 12)
    hs = travrs.superpixel_histograms(img, labels)
    x = travrs.traversability_cues(img, labels)
    assert x.shape == (labels.max() + 1, 6)
    for j, cue in enumerate(CUES):
        np.testing.assert_allclose(x[:, j], ref_g(hs["superpixels"][cue], hs["window"][cue]), rtol=1e-10, atol=1e-12)
    x3 = travrs.traversability_cues(img, labels, floor=1e-3)
    for j, cue in enumerate(CUES):
        np.testing.assert_allclose(x3[:, j], ref_g(hs["superpixels"][cue], hs["window"][cue], 1e-3), rtol=1e-10, atol=1e-12)
    assert np.all(np.isfinite(x)) and np.all(x >= 0) and np.all(x <= 2 * np.log(1e6) + 1e-9)


def test_cues_of_empty_histograms_are_g_of_the_uniform_histogram(rng):
    """A histogram with no counted pixel is uniform (Table 1 note), and its cue
    is G(uniform || window), not 0: a grey superpixel's hue, and a label with
    no pixel at all. The cues are compared with G of histograms built here
    from the per-pixel bins, with the window counted directly."""
    img = smooth_image(rng)
    h, w = img.shape[:2]
    labels = (np.arange(w)[None, :] // 20 + 4 * (np.arange(h)[:, None] // 15)).astype(np.int32)
    labels[5:15, 5:25] = 16  # exactly the grey patch: no pixel counts for hue
    labels[labels == 7] = -1  # label 7 has no pixel
    n = 17
    bins = travrs.descriptor_bins(img)
    ref = ref_histograms(bins, labels, n)
    x, y, ww, hh = travrs.paper_safe_window(h, w)
    win = ref_histograms({c: bins[c][y : y + hh, x : x + ww] for c in CUES}, np.zeros((hh, ww), np.int64), 1)
    got = travrs.traversability_cues(img, labels)
    assert got.shape == (n, 6)
    assert np.all(bins["hue"][5:15, 5:25] == SKIP)
    for j, cue in enumerate(CUES):
        np.testing.assert_allclose(got[:, j], ref_g(ref[cue], win[cue][0]), rtol=1e-10, atol=1e-12, err_msg=cue)
    # the empty ones are far from 0: the window's hue is not uniform
    uniform_hue = ref_g(np.full(32, 1 / 32), win["hue"][0])
    assert uniform_hue > 0.1
    assert got[16, 0] == pytest.approx(uniform_hue, rel=1e-10)
    assert np.all(got[7] == pytest.approx([ref_g(np.full(BINS[c], 1 / BINS[c]), win[c][0]) for c in CUES], rel=1e-10))


# ----------------------------------------------------------------------------
# Bad input
# ----------------------------------------------------------------------------


def test_descriptor_bad_input(rng):
    img = smooth_image(rng)
    labels = np.zeros(img.shape[:2], np.int32)
    with pytest.raises(TypeError, match="image"):
        travrs.descriptor_bins(img.astype(np.float32))
    with pytest.raises(ValueError, match="image"):
        travrs.descriptor_bins(np.zeros((0, 5, 3), np.uint8))
    with pytest.raises(TypeError, match="labels"):
        travrs.superpixel_histograms(img, labels.astype(float))
    with pytest.raises(ValueError, match="labels"):
        travrs.superpixel_histograms(img, labels[1:])
    with pytest.raises(ValueError, match="labels"):
        travrs.superpixel_histograms(img, np.full(img.shape[:2], img.shape[0] * img.shape[1], np.int64))
    with pytest.raises(ValueError, match="int32"):
        travrs.superpixel_histograms(img, np.full(img.shape[:2], 2**40, np.int64))
    with pytest.raises(ValueError, match="safe_window"):
        travrs.superpixel_histograms(img, labels, safe_window=(70, 0, 20, 5))
    with pytest.raises(ValueError, match="safe_window"):
        travrs.superpixel_histograms(img, labels, safe_window=(0, 0, 0, 5))
    with pytest.raises(ValueError, match="safe_window"):
        travrs.superpixel_histograms(img, labels, safe_window=(-1, 0, 5, 5))
    tiny = np.zeros((7, 50, 3), np.uint8)
    with pytest.raises(ValueError, match="safe window"):
        travrs.superpixel_histograms(tiny, np.zeros((7, 50), np.int32))
    with pytest.raises(ValueError, match="floor"):
        travrs.traversability_cues(img, labels, floor=0.0)
    with pytest.raises(ValueError, match="m"):
        travrs.g_statistic(np.ones((3, 4)) / 4, np.ones(5) / 5)
    with pytest.raises(ValueError, match="histogram"):
        travrs.g_statistic([0.5, np.nan], [0.5, 0.5])
    with pytest.raises(TypeError, match="s"):
        travrs.g_statistic("abc", [0.5, 0.5])


def test_superpixel_free_label_map(rng):
    img = smooth_image(rng)
    labels = np.full(img.shape[:2], -1, np.int32)
    got = travrs.superpixel_histograms(img, labels)
    assert all(v.shape == (0, BINS[c]) for c, v in got["superpixels"].items())
    assert got["sizes"].shape == (0,)
    assert travrs.traversability_cues(img, labels).shape == (0, 6)


def test_results_do_not_depend_on_thread_count(shared_data, rng):
    img = cv2.resize(real_image(shared_data), (640, 480), interpolation=cv2.INTER_LINEAR)
    labels = random_labels(rng, img.shape[:2], 300)
    try:
        travrs.set_num_threads(1)
        a = travrs.traversability_cues(img, labels), travrs.descriptor_bins(img)
        travrs.set_num_threads(3)
        b = travrs.traversability_cues(img, labels), travrs.descriptor_bins(img)
    finally:
        travrs.set_num_threads(0)
    np.testing.assert_array_equal(a[0], b[0])
    for cue in CUES:
        np.testing.assert_array_equal(a[1][cue], b[1][cue])


def test_largest_int32_label_is_an_error_naming_labels():
    # max + 1 overflowed i32: the message said "0 regions".
    img = np.zeros((4, 4, 3), np.uint8)
    labels = np.zeros((4, 4), np.int32)
    labels[0, 0] = np.iinfo(np.int32).max
    with pytest.raises(ValueError, match=r"^labels: expected labels below the number of pixels \(16\), got 2147483648"):
        travrs.superpixel_histograms(img, labels, (0, 0, 2, 2))


def test_byte_swapped_arrays_are_named_as_such():
    features = np.ones((2, 2, 3), dtype=">f4")
    with pytest.raises(TypeError, match="non-native byte order"):
        travrs.masked_mean(features, np.ones((2, 2), bool))
