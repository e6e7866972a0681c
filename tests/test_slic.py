"""travrs.slic: SLIC superpixels (Achanta et al., 2012), checked from Python.

Independent references: a short NumPy implementation of the same k-means
(same grid, seed perturbation, windows and distance; scikit-image's rgb2lab),
one of merge="largest" on scipy's connected components, scikit-image's
label() for 4-connectivity, and scikit-image's slic for boundary quality on
the labelled images.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

import travrs
from travrs import metrics
from travrs.datasets import load_labelled

skimage = pytest.importorskip("skimage")
from skimage.color import rgb2lab  # noqa: E402
from skimage.measure import label as sk_label  # noqa: E402
from skimage.segmentation import slic as sk_slic  # noqa: E402


# ------------------------------------------------------------------ helpers


def scene(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Gradients, a disc, a bar and a rectangle, with noise (H×W×3 uint8)."""
    y, x = np.mgrid[:h, :w]
    img = np.stack([255 * x / w, 255 * y / h, np.full((h, w), 128.0)], axis=-1)
    img[(x - 0.3 * w) ** 2 + (y - 0.6 * h) ** 2 < (0.2 * h) ** 2] = (220, 40, 40)
    img[(x > 0.55 * w) & (x < 0.65 * w)] = (30, 30, 200)
    img[(x > 0.7 * w) & (x < 0.9 * w) & (y > 0.1 * h) & (y < 0.4 * h)] = (250, 250, 120)
    img += rng.normal(0, 6, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def n_components_4(labels: np.ndarray) -> int:
    """4-connected regions of equal value (scikit-image), -1 excluded."""
    return int(sk_label(labels + 1, background=0, connectivity=1).max())


def assert_valid(labels: np.ndarray, shape) -> int:
    """int32, contiguous from 0, every label one 4-connected region."""
    assert labels.dtype == np.int32 and labels.shape == shape
    inside = labels[labels >= 0]
    n = int(inside.max()) + 1
    np.testing.assert_array_equal(np.unique(inside), np.arange(n))
    assert n_components_4(labels) == n
    return n


def round_half_up(v: float) -> int:
    return int(math.floor(v + 0.5))


def reference_slic(img: np.ndarray, k: int, m: float, max_iter: int) -> np.ndarray:
    """The algorithm of travrs.slic in plain NumPy (subsample=1, no
    connectivity step): grid seeds at cell centres, moved to the lowest
    gradient of their 3×3 neighbourhood, ±one-cell windows,
    D² = d_lab² + (m/S)² d_xy², ties to the lower index, unreached pixels
    keep their label, centres to the mean of their pixels, early stop at a
    fixed point. Labels renumbered in raster order of first appearance."""
    h, w = img.shape[:2]
    lab = rgb2lab(img)
    nx = min(max(round_half_up(math.sqrt(k * w / h)), 1), w)
    ny = min(max(round_half_up(k / nx), 1), h)
    nx = min(max(round_half_up(k / ny), 1), w)
    sx, sy = w / nx, h / ny
    s = math.sqrt(h * w / k)
    weight = (m / s) ** 2

    def grad(x: int, y: int) -> float:
        xl, xr, yu, yd = max(x - 1, 0), min(x + 1, w - 1), max(y - 1, 0), min(y + 1, h - 1)
        return float(((lab[y, xr] - lab[y, xl]) ** 2).sum() + ((lab[yd, x] - lab[yu, x]) ** 2).sum())

    centres = []
    for i in range(ny):
        for j in range(nx):
            px, py = min(int((j + 0.5) * sx), w - 1), min(int((i + 0.5) * sy), h - 1)
            if sx >= 3 and sy >= 3:
                best = (grad(px, py), px, py)
                for yy in range(max(py - 1, 0), min(py + 1, h - 1) + 1):
                    for xx in range(max(px - 1, 0), min(px + 1, w - 1) + 1):
                        g = grad(xx, yy)
                        if g < best[0]:
                            best = (g, xx, yy)
                px, py = best[1], best[2]
            centres.append([*lab[py, px], px, py])
    centres = np.array(centres, dtype=np.float64)
    col = np.minimum(((np.arange(w) + 0.5) / sx).astype(int), nx - 1)
    row = np.minimum(((np.arange(h) + 0.5) / sy).astype(int), ny - 1)
    labels = row[:, None] * nx + col[None, :]
    yy, xx = np.mgrid[:h, :w]
    for it in range(max_iter):
        dist = np.full((h, w), np.inf)
        new = labels.copy()
        for c, (cl, ca, cb, cx, cy) in enumerate(centres):
            x0, x1 = max(math.ceil(cx - sx), 0), min(math.floor(cx + sx) + 1, w)
            y0, y1 = max(math.ceil(cy - sy), 0), min(math.floor(cy + sy) + 1, h)
            win = np.s_[y0:y1, x0:x1]
            d = ((lab[win] - (cl, ca, cb)) ** 2).sum(-1) + weight * ((xx[win] - cx) ** 2 + (yy[win] - cy) ** 2)
            better = d < dist[win]
            dist[win][better] = d[better]
            new[win][better] = c
        changed = (new != labels).any()
        labels = new
        if it > 0 and not changed:
            break
        if it + 1 < max_iter:
            for c in range(len(centres)):
                sel = labels == c
                if sel.any():
                    centres[c] = [*lab[sel].mean(0), xx[sel].mean(), yy[sel].mean()]
    _, first = np.unique(labels.ravel(), return_index=True)
    order = np.argsort(first)
    remap = np.empty(labels.max() + 1, dtype=np.int32)
    remap[np.unique(labels.ravel())[order]] = np.arange(len(order))
    return remap[labels]


def n_seeds(h: int, w: int, k: int) -> int:
    """Seeds of the grid without a mask (docs/slic.md, step 2)."""
    nx = min(max(round_half_up(math.sqrt(k * w / h)), 1), w)
    ny = min(max(round_half_up(k / nx), 1), h)
    nx = min(max(round_half_up(k / ny), 1), w)
    return nx * ny


def components(raw: np.ndarray):
    """4-connected components of equal label (scipy), numbered in raster
    order of their first pixel: the map (-1 where raw < 0), their sizes, and
    which of them are bodies (the largest of each label, ties: the first)."""
    comp = np.full(raw.shape, -1, np.int64)
    n = 0
    for v in np.unique(raw[raw >= 0]):
        lab, k = ndimage.label(raw == v)  # the default structure is 4-connectivity
        comp[lab > 0] = lab[lab > 0] - 1 + n
        n += k
    flat = comp.ravel()
    inside = np.flatnonzero(flat >= 0)
    ids, first = np.unique(flat[inside], return_index=True)
    remap = np.empty(n, np.int64)
    remap[ids[np.argsort(inside[first])]] = np.arange(n)
    comp[comp >= 0] = remap[comp[comp >= 0]]
    sizes = np.bincount(comp[comp >= 0], minlength=n)
    value = np.empty(n, np.int64)
    value[comp[comp >= 0]] = raw[comp >= 0]
    body = np.zeros(n, bool)
    for v in np.unique(value):
        members = np.flatnonzero(value == v)
        body[members[np.argmax(sizes[members])]] = True  # argmax: the first of the largest
    return comp, sizes, body


def reference_largest(raw: np.ndarray, min_size: int) -> np.ndarray:
    """merge="largest" as docs/slic.md states it, on the k-means labels:
    kept = bodies and components of at least min_size; a fragment touching
    kept components joins the largest (then earliest); the others, round by
    round, the largest (then earliest) kept component among those their
    neighbours decided in the previous round joined; fragments never reached
    become one label per connected group; labels in raster order."""
    comp, sizes, body = components(raw)
    n = len(sizes)
    kept = body | (sizes >= min_size)
    neighbours = [set() for _ in range(n)]
    for a, b in ((comp[:, :-1], comp[:, 1:]), (comp[:-1], comp[1:])):
        touch = (a >= 0) & (b >= 0) & (a != b)
        for x, y in set(zip(a[touch].tolist(), b[touch].tolist())):
            neighbours[x].add(y)
            neighbours[y].add(x)
    target = {c: c for c in range(n) if kept[c]}
    while True:
        decided = {}
        for c in range(n):
            if c not in target:
                options = [target[d] for d in neighbours[c] if d in target]
                if options:
                    decided[c] = min(options, key=lambda t: (-sizes[t], t))
        if not decided:
            break
        target.update(decided)
    for c in range(n):
        if c not in target:
            group, stack = {c}, [c]
            while stack:
                for d in neighbours[stack.pop()]:
                    if d not in target and d not in group:
                        group.add(d)
                        stack.append(d)
            target.update({d: c for d in group})
    group_of = np.array([target[c] for c in range(n)])[comp[comp >= 0]]
    _, first, inverse = np.unique(group_of, return_index=True, return_inverse=True)
    out = np.full(raw.shape, -1, np.int32)
    out[comp >= 0] = np.argsort(np.argsort(first))[inverse]
    return out


def texture(h: int, w: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform random RGB: k-means on it leaves many small fragments."""
    return rng.integers(0, 256, (h, w, 3), dtype=np.uint8)


# ----------------------------------------------------------- the algorithm


def test_matches_numpy_reference_of_the_same_kmeans(rng):
    img = scene(48, 64, rng)
    ours = travrs.slic(img, 24, 10.0, max_iter=6, enforce_connectivity=False, subsample=1)
    ref = reference_slic(img, 24, 10.0, max_iter=6)
    # Lab differs from skimage's in the fourth digit: a pixel may flip at a
    # near-tie, nothing more.
    assert np.mean(ours == ref) > 0.995
    assert metrics.adjusted_rand_index(ours, ref) > 0.99


def test_two_colour_halves_split_at_the_colour_edge():
    # K = 2 on 10×20: seeds at the centres of two 10×10 cells. With little
    # compactness the boundary follows the colour edge at column 7.
    img = np.zeros((10, 20, 3), np.uint8)
    img[:, :7] = (200, 30, 30)
    img[:, 7:] = (30, 30, 200)
    for distance in ("euclidean", "manhattan"):
        labels = travrs.slic(img, 2, 1.0, distance=distance)
        expected = np.zeros((10, 20), np.int32)
        expected[:, 7:] = 1
        np.testing.assert_array_equal(labels, expected)


@pytest.mark.parametrize("k", [30, 100, 300, 800])
@pytest.mark.parametrize("distance", ["euclidean", "manhattan"])
@pytest.mark.parametrize("merge", ["earlier", "largest"])
def test_synthetic_labels_connected_and_count_near_k(rng, k, distance, merge):
    img = scene(180, 240, rng)
    labels = travrs.slic(img, k, 30.0, distance=distance, merge=merge)
    n = assert_valid(labels, (180, 240))
    assert 0.85 * k <= n <= 1.15 * k


@pytest.mark.parametrize("seed", range(4))
def test_largest_merge_matches_a_reference_of_its_rule(seed):
    """merge="largest" against reference_largest (scipy components, the
    rule as docs/slic.md states it) on the k-means labels of the same call."""
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(30, 90)), int(rng.integers(30, 120))
    k = int(rng.integers(10, 150))
    img = texture(h, w, rng) if seed % 2 == 0 else scene(h, w, rng)
    for msf in (0.5, 1.0):
        raw = travrs.slic(img, k, 30.0, enforce_connectivity=False, min_size_factor=msf)
        min_size = int(msf * h * w / n_seeds(h, w, k))
        ours = travrs.slic(img, k, 30.0, min_size_factor=msf, merge="largest")
        np.testing.assert_array_equal(ours, reference_largest(raw, min_size))


def test_largest_merge_on_the_audit_example():
    """The image of the audit that found fragments left on their own
    (57×83 random texture, K = 100, min_size = 22 px): merge="largest" gave
    168 labels, 84 of them under min_size and 64 made only of fragments."""
    img = texture(57, 83, np.random.default_rng(0))
    raw = travrs.slic(img, 100, 30.0, enforce_connectivity=False, subsample=1)
    labels = travrs.slic(img, 100, 30.0, merge="largest", subsample=1)
    n = assert_valid(labels, img.shape[:2])
    _, sizes, body = components(raw)
    kept = body | (sizes >= 22)
    assert n == kept.sum() == 104


@pytest.mark.parametrize("seed", range(6))
def test_largest_merge_leaves_no_fragment_on_its_own(seed):
    """Random images: every label is one 4-connected region holding exactly
    one kept component (a body or a component of at least min_size), so no
    label is made of fragments alone, a label under min_size holds a body
    that is itself under min_size, and the count is that of the kept
    components, within ±15% of K."""
    rng = np.random.default_rng(100 + seed)
    h, w, k = 96, 128, [50, 100, 200][seed % 3]
    img = texture(h, w, rng) if seed < 3 else scene(h, w, rng)
    raw = travrs.slic(img, k, 30.0, enforce_connectivity=False)
    labels = travrs.slic(img, k, 30.0, merge="largest")
    n = assert_valid(labels, (h, w))
    min_size = int(0.5 * h * w / n_seeds(h, w, k))
    comp, sizes, body = components(raw)
    kept = body | (sizes >= min_size)
    # Each component lies in one output label (a coarsening of the components).
    pairs = np.unique(np.stack([comp.ravel(), labels.ravel()]), axis=1)
    assert pairs.shape[1] == len(sizes)
    kept_per_label = np.bincount(labels.ravel()[np.unique(comp.ravel(), return_index=True)[1][kept]], minlength=n)
    np.testing.assert_array_equal(kept_per_label, 1)
    out_sizes = np.bincount(labels.ravel(), minlength=n)
    for lab in np.flatnonzero(out_sizes < min_size):
        inside = np.unique(comp[labels == lab])
        assert (body[inside] & (sizes[inside] < min_size)).any(), (lab, out_sizes[lab])
    assert n == kept.sum()
    assert 0.85 * k <= n <= 1.15 * k


def test_real_images_connected_and_count_near_k(shared_data):
    cases = [("ycor", "ycor-trail", (320, 240)), ("camvid", "camvid-road", (320, 240)), ("static-traversability", "static", None)]
    for folder, protocol, size in cases:
        for i, item in enumerate(load_labelled(shared_data / folder, protocol, size=size)):
            if i >= 2:
                break
            h, w = item.image.shape[:2]
            for k in (50, 150, 400):
                for merge in ("earlier", "largest"):
                    labels = travrs.slic(item.image, k, merge=merge)
                    n = assert_valid(labels, (h, w))
                    assert 0.85 * k <= n <= 1.15 * k, (folder, item.name, k, merge, n)


def test_without_connectivity_labels_are_contiguous(rng):
    img = scene(90, 120, rng)
    labels = travrs.slic(img, 60, 30.0, enforce_connectivity=False)
    assert labels.dtype == np.int32
    n = int(labels.max()) + 1
    np.testing.assert_array_equal(np.unique(labels), np.arange(n))
    assert n <= 60 + 5  # at most one label per seed


def test_grey_image_gives_the_labels_of_its_rgb_copy(rng):
    grey = scene(70, 90, rng)[..., 1].copy()
    rgb = np.repeat(grey[..., None], 3, axis=-1)
    a = travrs.slic(grey, 40)
    b = travrs.slic(rgb, 40)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, travrs.slic(grey[..., None], 40))  # (H, W, 1)
    assert_valid(a, grey.shape)


def test_identical_labels_whatever_the_number_of_threads(rng):
    img = scene(150, 210, rng)
    mask = np.ones(img.shape[:2], bool)
    mask[:20] = False
    runs = {}
    try:
        for n in (1, 2, 3, 4):
            travrs.set_num_threads(n)
            runs[n] = [
                travrs.slic(img, 200),
                travrs.slic(img, 200, distance="manhattan", min_size_factor=0.25),
                travrs.slic(img, 200, subsample=1, merge="largest", mask=mask),
            ]
    finally:
        travrs.set_num_threads(0)
    for n in (2, 3, 4):
        for a, b in zip(runs[1], runs[n]):
            np.testing.assert_array_equal(a, b)


def test_layouts_give_the_labels_of_a_contiguous_copy(rng):
    big = scene(120, 160, rng)
    strided = big[::2, ::2]  # a view with steps: copied once
    fortran = np.asfortranarray(big)
    readonly = big.copy()
    readonly.setflags(write=False)
    np.testing.assert_array_equal(travrs.slic(strided, 50), travrs.slic(np.ascontiguousarray(strided), 50))
    np.testing.assert_array_equal(travrs.slic(fortran, 50), travrs.slic(big, 50))
    np.testing.assert_array_equal(travrs.slic(readonly, 50), travrs.slic(big, 50))
    before = big.copy()
    travrs.slic(big, 50)
    np.testing.assert_array_equal(big, before)  # input untouched


def test_mask(rng):
    img = scene(120, 160, rng)
    yy, xx = np.mgrid[:120, :160]
    mask = (xx - 80) ** 2 + (yy - 60) ** 2 < 50**2
    labels = travrs.slic(img, 100, mask=mask)
    np.testing.assert_array_equal(labels < 0, ~mask)
    assert (labels[~mask] == -1).all()
    n = assert_valid(labels, mask.shape)
    assert 85 <= n <= 115  # K counts superpixels inside the mask
    # All-True mask: the result without a mask. All-False: nothing.
    full = np.ones(mask.shape, bool)
    np.testing.assert_array_equal(travrs.slic(img, 100, mask=full), travrs.slic(img, 100))
    assert (travrs.slic(img, 100, mask=np.zeros(mask.shape, bool)) == -1).all()
    # A non-contiguous mask is copied once.
    wide = np.zeros((120, 320), bool)
    wide[:, ::2] = mask
    np.testing.assert_array_equal(travrs.slic(img, 100, mask=wide[:, ::2]), labels)


# -------------------------------------------------- quality vs scikit-image


@pytest.mark.parametrize(
    "folder, protocol, size, k, n_images",
    [
        ("ycor", "ycor-trail", (320, 240), 400, 6),
        ("camvid", "camvid-road", (320, 240), 400, 6),
        ("static-traversability", "static", None, 100, 20),
    ],
)
def test_boundary_quality_at_least_scikit_image(shared_data, folder, protocol, size, k, n_images):
    """Mean boundary recall (2 px) and undersegmentation error against the
    ground-truth segments (connected regions of the class map), with the
    same n_segments and compactness 30. Margins: recall at most 0.01 below
    scikit-image's, error at most 0.002 above (measured: recall +0.007 to
    +0.025, error -0.001 to -0.005)."""
    br, ue = [], []
    for i, item in enumerate(load_labelled(shared_data / folder, protocol, size=size)):
        if i >= n_images:
            break
        gt = metrics.connected_segments(item.labels)
        ours = travrs.slic(item.image, k, 30.0)
        ref = sk_slic(item.image, n_segments=k, compactness=30.0, start_label=0)
        br.append((metrics.boundary_recall(ours, gt, 2), metrics.boundary_recall(ref, gt, 2)))
        ue.append((metrics.undersegmentation_error(ours, gt), metrics.undersegmentation_error(ref, gt)))
    br_ours, br_ref = np.mean(br, axis=0)
    ue_ours, ue_ref = np.mean(ue, axis=0)
    assert br_ours >= br_ref - 0.01, (br_ours, br_ref)
    assert ue_ours <= ue_ref + 0.002, (ue_ours, ue_ref)


# ------------------------------------------------------------- bad input


@pytest.fixture
def img(rng):
    return scene(20, 30, rng)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((20, 30, 3), np.float64),
        np.zeros((20, 30, 3), np.uint16),
        np.zeros((20, 30), np.int32),
        [[0, 1], [2, 3]],
        None,
    ],
)
def test_wrong_type_is_type_error(bad):
    with pytest.raises(TypeError, match="image"):
        travrs.slic(bad)


@pytest.mark.parametrize("shape", [(30,), (20, 30, 2), (20, 30, 4), (2, 20, 30, 3), (0, 30, 3), (20, 0), (0, 0)])
def test_wrong_shape_is_value_error(shape):
    with pytest.raises(ValueError, match="image"):
        travrs.slic(np.zeros(shape, np.uint8), 1)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(n_segments=0), "n_segments"),
        (dict(n_segments=-3), "n_segments"),
        (dict(n_segments=601), "n_segments"),
        (dict(compactness=0.0), "compactness"),
        (dict(compactness=-1.0), "compactness"),
        (dict(compactness=float("nan")), "compactness"),
        (dict(compactness=float("inf")), "compactness"),
        (dict(max_iter=0), "max_iter"),
        (dict(max_iter=-1), "max_iter"),
        (dict(max_iter=10_001), "max_iter"),  # 10**9 used to run for hours
        (dict(subsample=0), "subsample"),
        (dict(min_size_factor=-0.1), "min_size_factor"),
        (dict(min_size_factor=1.5), "min_size_factor"),
        (dict(min_size_factor=float("nan")), "min_size_factor"),
        (dict(distance="chebyshev"), "distance"),
        (dict(merge="random"), "merge"),
    ],
)
def test_bad_parameter_is_value_error_naming_it(img, kwargs, name):
    kwargs = {"n_segments": 10, **kwargs}
    with pytest.raises(ValueError, match=rf"^{name}: expected"):
        travrs.slic(img, **kwargs)


def test_extreme_but_valid_parameters(img):
    for k in (1, 600):  # one superpixel; one per pixel
        assert_valid(travrs.slic(img, k), (20, 30))
    assert_valid(travrs.slic(img, 10, compactness=1e-6), (20, 30))
    assert_valid(travrs.slic(img, 10, compactness=1e6, max_iter=1), (20, 30))
    # Space alone decides once compactness dwarfs colour distances: a huge
    # value (whose squared weight would overflow f32) gives what 1e12 gives.
    huge = travrs.slic(img, 10, compactness=1e300, enforce_connectivity=False)
    np.testing.assert_array_equal(huge, travrs.slic(img, 10, compactness=1e12, enforce_connectivity=False))
    assert_valid(huge, (20, 30))
    assert_valid(travrs.slic(np.zeros((1, 1, 3), np.uint8), 1), (1, 1))


def test_bad_mask(img):
    # uint8 masks are read as != 0, like every mask argument of the package
    m = np.zeros((20, 30), np.uint8)
    m[:, :15] = 7
    np.testing.assert_array_equal(travrs.slic(img, 10, mask=m), travrs.slic(img, 10, mask=m != 0))
    with pytest.raises(TypeError, match="mask"):
        travrs.slic(img, 10, mask=np.ones((20, 30), np.float32))
    with pytest.raises(TypeError, match="mask"):
        travrs.slic(img, 10, mask=[[True] * 30] * 20)
    with pytest.raises(ValueError, match="mask"):
        travrs.slic(img, 10, mask=np.ones((30, 20), bool))
    with pytest.raises(ValueError, match="mask"):
        travrs.slic(img, 10, mask=np.ones((20, 30, 1), bool))


def test_docstring_cites_the_paper():
    doc = travrs.slic.__doc__ or ""
    assert "Achanta" in doc and "eq. 1" in doc
