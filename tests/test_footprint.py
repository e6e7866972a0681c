"""project_footprint and visible_fraction against exact ray casting (OpenCV
rays onto the ground plane, matplotlib point-in-polygon)."""

from __future__ import annotations

import numpy as np
import pytest

import travrs
from _footprint_reference import (
    camera_rotation,
    footprint_polygons,
    iou,
    lattice_points,
    reference_mask,
    reference_visible,
    transform,
)


def random_lens(rng, model, W):
    """A lens whose lens map is one-to-one over the whole image (the reference,
    OpenCV's iterative undistortion, is only meaningful there)."""
    if model == "none":
        return rng.uniform(0.6, 1.2) * W, None, "pinhole"
    if model == "plumb_bob":
        d = [rng.uniform(-0.25, 0.1), rng.uniform(-0.02, 0.08), rng.uniform(-1e-3, 1e-3), rng.uniform(-1e-3, 1e-3), rng.uniform(-0.01, 0.01)]
        return rng.uniform(0.95, 1.2) * W, d, "pinhole"
    if model == "rational":
        d = [rng.uniform(-0.3, 0.1), rng.uniform(-0.02, 0.08), rng.uniform(-1e-3, 1e-3), rng.uniform(-1e-3, 1e-3),
             rng.uniform(-0.01, 0.01), rng.uniform(0.0, 0.1), rng.uniform(0.0, 0.02), rng.uniform(0.0, 0.005)]
        return rng.uniform(0.95, 1.2) * W, d, "pinhole"
    d = [rng.uniform(-0.05, 0.08), rng.uniform(-0.02, 0.02), rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005)]
    return rng.uniform(0.5, 0.65) * W, d, "fisheye"


def random_scene(rng, model):
    W, H = [(640, 480), (480, 360), (320, 240)][rng.integers(3)]
    f, D, lens = random_lens(rng, model, W)
    K = np.array([[f, 0, W / 2 - 0.5 + rng.normal(0, 4)], [0, f * rng.uniform(0.98, 1.02), H / 2 - 0.5 + rng.normal(0, 4)], [0, 0, 1]])
    cam = travrs.Camera(K, W, H, D, lens)
    # The whole image must lie inside the lens's valid field of view.
    corners = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [-0.5, H - 0.5], [W - 0.5, H - 0.5]])
    assert np.isfinite(cam.unproject(corners)).all()

    yaw = rng.uniform(-np.pi, np.pi)
    pitch = rng.uniform(0.1, 0.8)
    height = rng.uniform(0.3, 1.5)
    pos = rng.uniform(-5, 5, 2)
    T = transform(camera_rotation(yaw, pitch, rng.uniform(-0.08, 0.08)), [pos[0], pos[1], height])

    # A path that starts behind the camera and passes under it.
    heading = yaw + rng.normal(0, 0.3)
    back = rng.uniform(0.5, 3.0)
    offset = rng.uniform(-0.5, 0.5)
    start = pos - back * np.array([np.cos(heading), np.sin(heading)]) + offset * np.array([-np.sin(heading), np.cos(heading)])
    n = int(rng.integers(3, 26))
    total = rng.uniform(2.0, 7.0)
    kappa = rng.uniform(-0.3, 0.3)
    ds = total / (n - 1)
    path = np.zeros((n, 3))
    path[0] = [start[0], start[1], heading]
    for k in range(1, n):
        x, y, th = path[k - 1]
        path[k] = [x + ds * np.cos(th), y + ds * np.sin(th), th + kappa * ds]
    width = rng.uniform(0.3, 1.0)
    length = 0.0 if rng.random() < 0.5 else rng.uniform(0.3, 1.2)
    return cam, K, D, lens, T, path, width, length


@pytest.mark.parametrize("model", ["none", "plumb_bob", "rational", "fisheye"])
def test_mask_matches_ray_casting_reference(model):
    rng = np.random.default_rng({"none": 1, "plumb_bob": 2, "rational": 3, "fisheye": 4}[model])
    scores = []
    for _ in range(10):
        cam, K, D, lens, T, path, width, length = random_scene(rng, model)
        mask, frac = travrs.project_footprint(cam, T, path, width, length)
        assert mask.dtype == np.bool_ and mask.shape == (cam.height, cam.width)
        ref, trusted = reference_mask(K, D, lens, cam.width, cam.height, T, footprint_polygons(path, width, length))
        assert trusted.mean() > 0.999
        ref, mask = ref & trusted, mask & trusted
        if ref.sum() < 500:  # too few pixels for a meaningful IoU: count disagreements
            assert (mask ^ ref).sum() <= 10
            continue
        scores.append(iou(mask, ref))
    assert len(scores) >= 6, "the generator should put most paths in view"
    assert min(scores) >= 0.97, scores
    assert np.mean(scores) >= 0.99, scores


def test_path_under_and_behind_a_steep_camera():
    """A camera looking steeply down over a path that runs from behind it to far
    ahead: a naive projection that drops the vertices behind the camera loses the
    polygon; clipping keeps the part in front."""
    W, H = 640, 480
    K = np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]])
    D = [-0.2, 0.04, 0.0, 0.0, 0.0]
    cam = travrs.Camera(K, W, H, D)
    T = transform(camera_rotation(0.0, 1.2, 0.0), [0.0, 0.0, 1.0])
    path = np.array([[-4.0, 0.0, 0.0], [8.0, 0.0, 0.0]])  # one long quad through the blind spot
    mask, frac = travrs.project_footprint(cam, T, path, 0.8)
    ref, trusted = reference_mask(K, np.array(D), "pinhole", W, H, T, footprint_polygons(path, 0.8, 0.0))
    assert ref.sum() > 20000
    assert iou(mask & trusted, ref & trusted) >= 0.99
    assert 0.0 < frac < 0.5  # most of the 12 m strip is out of view


def test_camera_looking_away_gives_empty_mask_and_zero():
    cam = travrs.Camera(np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]]), 640, 480)
    path = np.array([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    sky = transform(camera_rotation(0.0, -0.4), [0.0, 0.0, 1.0])  # looking up
    behind = transform(camera_rotation(np.pi, 0.5), [0.0, 0.0, 1.0])  # facing away
    for T in (sky, behind):
        mask, frac = travrs.project_footprint(cam, T, path, 0.6, 0.5)
        assert not mask.any() and frac == 0.0
        assert travrs.visible_fraction(cam, T, path, 0.6, 0.5) == 0.0


def test_folded_points_are_not_painted():
    """Strong barrel distortion: the polynomial folds back beyond r = 0.91 and a
    ground strip far to the side would land inside the image under the raw
    polynomial (cv2.projectPoints). It must not be painted or counted."""
    import cv2

    K = np.array([[300.0, 0, 159.5], [0, 300.0, 119.5], [0, 0, 1]])
    D = np.array([-0.4, 0.0, 0.0, 0.0, 0.0])
    cam = travrs.Camera(K, 320, 240, D)
    T = transform(camera_rotation(0.0, 0.0), [0.0, 0.0, 0.5])
    path = np.array([[1.0, -1.7, 0.0], [1.2, -1.7, 0.0]])
    corners = np.array([[1.0, -1.6, 0.0], [1.2, -1.8, 0.0]])
    pc = (corners - T[:3, 3]) @ T[:3, :3]
    uv, _ = cv2.projectPoints(pc.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    uv = uv.reshape(-1, 2)
    assert ((uv >= 0) & (uv < [320, 240])).all(), "OpenCV folds the strip into the image"
    assert np.isnan(cam.project(pc)).all()
    mask, frac = travrs.project_footprint(cam, T, path, 0.2)
    assert not mask.any() and frac == 0.0


@pytest.mark.parametrize("model", ["none", "plumb_bob", "fisheye"])
def test_visible_fraction_and_sample_points(model):
    rng = np.random.default_rng(7)
    for _ in range(8):
        cam, K, D, lens, T, path, width, length = random_scene(rng, model)
        polys = footprint_polygons(path, width, length)
        s = width / 8
        ref_pts = lattice_points(polys, s)
        pts = travrs.footprint_sample_points(path, width, length)
        # Same lattice (order: by row, then column).
        order = np.lexsort((ref_pts[:, 0], ref_pts[:, 1]))
        np.testing.assert_allclose(pts, ref_pts[order], atol=1e-9)
        seen = reference_visible(K, D, lens, cam.width, cam.height, T, ref_pts)
        expected = seen.mean() if len(ref_pts) else 0.0
        _, frac = travrs.project_footprint(cam, T, path, width, length)
        assert frac == pytest.approx(expected, abs=1e-12)
        assert travrs.visible_fraction(cam, T, path, width, length) == frac
        # A custom spacing changes the lattice only.
        n2 = len(travrs.footprint_sample_points(path, width, length, sample_spacing=s / 2))
        assert n2 == len(lattice_points(polys, s / 2))


def test_a_footprint_between_the_lattice_points_still_has_a_visible_fraction():
    # 3 cm of path in full view: the mask had 11 pixels, the fraction 0.0
    # (no lattice point inside, 0/0), and 1.0 once shifted by 1 cm.
    K = np.array([[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]])
    cam, T = travrs.Camera(K, 64, 48), travrs.forward_camera_mount(1.0, 0.3)
    for x0 in (2.00, 2.01):
        mask, frac = travrs.project_footprint(cam, T, np.array([[x0, 0, 0], [x0 + 0.03, 0, 0]]), 0.5)
        assert mask.sum() > 0 and frac == 1.0, (x0, mask.sum(), frac)
    pts = travrs.footprint_sample_points(np.array([[2.0, 0, 0], [2.03, 0, 0]]), 0.5)
    np.testing.assert_allclose(pts, [[2.015, 0.0]], atol=1e-12)


def test_polygons_follow_the_conventions():
    path = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, np.pi / 2], [1.0, 1.0, np.pi / 2]])
    got = travrs.footprint_polygons(path, 0.5, 0.4)
    want = footprint_polygons(path, 0.5, 0.4)
    assert got.shape == (5, 4, 2)
    np.testing.assert_allclose(got, np.stack(want), atol=1e-12)
    # Facing +x, the left side is +y.
    np.testing.assert_allclose(got[0, 0], [0.0, 0.25], atol=1e-12)


def test_single_pose_path():
    cam = travrs.Camera(np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]]), 640, 480)
    T = transform(camera_rotation(0.0, 0.5), [0.0, 0.0, 1.0])
    one = np.array([[2.0, 0.0, 0.3]])
    mask, frac = travrs.project_footprint(cam, T, one, 0.6)  # no length: no area
    assert not mask.any() and frac == 0.0
    mask, frac = travrs.project_footprint(cam, T, one, 0.6, 0.8)  # the body rectangle
    ref, _ = reference_mask(cam.K, None, "pinhole", 640, 480, T, footprint_polygons(one, 0.6, 0.8))
    assert ref.sum() > 1000 and iou(mask, ref) >= 0.99 and frac == 1.0
    # A 1-D pose works as a one-pose path.
    m1, _ = travrs.project_footprint(cam, T, one[0], 0.6, 0.8)
    assert (m1 == mask).all()


def test_same_result_on_any_thread_count():
    rng = np.random.default_rng(11)
    cam, K, D, lens, T, path, width, length = random_scene(rng, "plumb_bob")
    try:
        travrs.set_num_threads(1)
        a = travrs.project_footprint(cam, T, path, width, length)
        travrs.set_num_threads(2)
        b = travrs.project_footprint(cam, T, path, width, length)
    finally:
        travrs.set_num_threads(0)
    assert (a[0] == b[0]).all() and a[1] == b[1]


# ------------------------------------------------------------------ bad input


@pytest.fixture
def setup():
    cam = travrs.Camera(np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]]), 640, 480)
    T = transform(camera_rotation(0.0, 0.5), [0.0, 0.0, 1.0])
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    return cam, T, path


def test_nan_pose_is_rejected(setup):
    cam, T, path = setup
    bad = path.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"path: pose 1"):
        travrs.project_footprint(cam, T, bad, 0.5)


def test_far_or_degenerate_footprints(setup):
    cam, T, path = setup
    with pytest.raises(ValueError, match=r"path: pose 1 .* ≤ 1e9 m"):
        travrs.project_footprint(cam, T, [[0, 0, 0], [1e12, 0, 0]], 0.5)
    with pytest.raises(ValueError, match=r"^sample_spacing: .*default: width / 8"):
        travrs.project_footprint(cam, T, path, 1e-9)
    # Two identical poses: a quadrilateral of no area.
    mask, frac = travrs.project_footprint(cam, T, [[1, 0, 0], [1, 0, 0]], 0.5)
    assert not mask.any() and frac == 0.0


@pytest.mark.parametrize("width", [0.0, -0.5, float("nan"), float("inf")])
def test_bad_width(setup, width):
    cam, T, path = setup
    with pytest.raises(ValueError, match=r"^width: expected a finite number > 0"):
        travrs.project_footprint(cam, T, path, width)


def test_bad_length_and_spacing(setup):
    cam, T, path = setup
    with pytest.raises(ValueError, match=r"^length"):
        travrs.project_footprint(cam, T, path, 0.5, -0.1)
    with pytest.raises(ValueError, match=r"^sample_spacing"):
        travrs.project_footprint(cam, T, path, 0.5, sample_spacing=0.0)


@pytest.mark.parametrize(
    "path, err, match",
    [
        (np.zeros((0, 3)), ValueError, r"path: expected at least one pose"),
        (np.zeros((4, 2)), ValueError, r"path: expected an N×3 array"),
        ([["a", "b", "c"]], TypeError, r"path: expected"),
    ],
)
def test_bad_path_shapes(setup, path, err, match):
    cam, T, _ = setup
    with pytest.raises(err, match=match):
        travrs.project_footprint(cam, T, path, 0.5)


def _non_rigid(T):
    scaled = T.copy()
    scaled[:3, :3] *= 1.01
    reflected = T.copy()
    reflected[:3, 0] *= -1
    last = T.copy()
    last[3] = [0, 0, 0.1, 1]
    sheared = T.copy()
    sheared[0, 1] += 1e-3
    nan = T.copy()
    nan[0, 3] = np.nan
    return [
        (scaled, r"not orthonormal"),
        (reflected, r"determinant"),
        (last, r"last row"),
        (sheared, r"not orthonormal"),
        (nan, r"finite"),
        (T[:3], r"4×4"),
    ]


def test_non_rigid_transforms_are_rejected(setup):
    cam, T, path = setup
    for bad, match in _non_rigid(T):
        with pytest.raises(ValueError, match=r"^T_world_camera: .*" + match):
            travrs.project_footprint(cam, bad, path, 0.5)
        with pytest.raises(ValueError, match=match):
            travrs.check_rigid_transform(bad)
    # Within the documented tolerance (1e-6): accepted.
    near = T.astype(np.float32).astype(np.float64)
    travrs.project_footprint(cam, near, path, 0.5)
    np.testing.assert_array_equal(travrs.check_rigid_transform(T), T)


def test_camera_argument_type(setup):
    _, T, path = setup
    with pytest.raises(TypeError):
        travrs.project_footprint("camera", T, path, 0.5)
