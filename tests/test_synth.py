"""travrs.synth: the synthetic sequences' geometry and exact masks, checked
against OpenCV's projection of world points and closed-form geometry."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import travrs
from travrs import synth


def project_world(points, T_world_camera, spec):
    """Pixels of world points through cv2.projectPoints / cv2.fisheye.projectPoints
    (independent of the renderer's ray code), and their depth along z_cam."""
    T_cw = np.linalg.inv(T_world_camera)
    rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
    tvec = T_cw[:3, 3]
    pc = points @ T_cw[:3, :3].T + tvec
    K = np.asarray(spec.K)
    D = np.asarray(spec.distortion, np.float64)
    if spec.model == "fisheye":
        D4 = np.zeros(4)
        D4[: len(D)] = D
        px = cv2.fisheye.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, K, D4)[0]
    else:
        px = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, tvec, K, D if len(D) else None)[0]
    return px.reshape(-1, 2), pc


CAMERAS = [
    ("pinhole", None),
    ("pinhole", (-0.25, 0.06, 0.001, -0.0005, 0.0)),
    ("fisheye", (0.05, -0.01, 0.002, -0.001)),
]


@pytest.mark.parametrize("model,dist", CAMERAS)
def test_road_and_verge_points_land_on_the_mask(model, dist):
    """World points well inside the road project (OpenCV) onto mask pixels
    whose depth matches, unless an obstacle is nearer; points well off the
    road land on non-road pixels."""
    seq = synth.default_sequence(60, width=200, height=150, distortion=dist, model=model, hfov_deg=80.0)
    rng = np.random.default_rng(1)
    checked_road = checked_off = 0
    for k in (0, 25, 59):
        fr = seq[k]
        x0 = fr.pose[0]
        xs = rng.uniform(x0 + 0.5, x0 + 12.0, 3000)
        c, _ = seq.scene.centreline(xs)
        hw = seq.scene.half_width(xs)
        for kind, lat in (("road", rng.uniform(-0.8, 0.8, xs.size) * hw),
                          ("off", np.sign(rng.uniform(-1, 1, xs.size)) * (hw + rng.uniform(0.5, 4.0, xs.size)))):
            pts = np.stack([xs, c + lat, np.zeros_like(xs)], axis=1)
            px, pc = project_world(pts, fr.T_world_camera, fr.camera)
            u = np.rint(px[:, 0]).astype(int)
            v = np.rint(px[:, 1]).astype(int)
            ok = (pc[:, 2] > 0.1) & (u >= 0) & (u < 200) & (v >= 0) & (v < 150)
            dist_pt = np.linalg.norm(pts - fr.T_world_camera[:3, 3], axis=1)
            # A pixel centre's ray hits the ground up to ~a pixel's footprint
            # away from the point; skip points whose pixel straddles the edge.
            ok &= np.abs(px[:, 0] - u) < 0.35
            ok &= np.abs(px[:, 1] - v) < 0.35
            ok &= fr.labels[v.clip(0, 149), u.clip(0, 199)] != synth.INVALID
            uu, vv = u[ok], v[ok]
            t = dist_pt[ok]
            if kind == "road":
                lab = fr.labels[vv, uu]
                assert np.all((lab == synth.ROAD) | (lab == synth.OBSTACLE))
                seen = lab == synth.ROAD
                assert np.all(fr.mask[vv, uu] == seen)
                # Depth of the pixel = distance to the point, up to the ray
                # length change over 0.5 px at the ground's grazing angle:
                # dt ≈ 0.5 · t² / (f · camera height) per pixel.
                f = fr.camera.K[0, 0]
                h = fr.T_world_camera[2, 3]
                tol = 0.6 * t * t / (f * h) + 1e-3
                assert np.all(np.abs(fr.depth[vv, uu][seen] - t[seen]) <= tol[seen])
                # Occluded points: something nearer is in the way (up to the
                # same half-pixel slack: a ray grazing the point's edge).
                assert np.all(fr.depth[vv, uu][~seen] < t[~seen] + tol[~seen])
                checked_road += int(seen.sum())
            else:
                assert not np.any(fr.mask[vv, uu])
                checked_off += int(ok.sum())
    assert checked_road > 500 and checked_off > 300


def test_level_camera_horizon_is_the_principal_row():
    """A level pinhole camera sees the ground exactly below row cy (rays with
    a downward component) and never above it."""
    scene = synth.Scene(obstacles=[])
    cam = synth.default_camera(160, 121, 60.0)
    T = travrs.forward_camera_mount(1.0)
    image, labels, depth = scene.render(cam, T)
    cy = 60
    ground = (labels == synth.ROAD) | (labels == synth.GRASS) | (labels == synth.ROUGH)
    assert not ground[: cy + 1].any()
    assert ground[cy + 1 :].all() or (labels[cy + 1 :] == synth.BACKGROUND).any()
    # Bottom row: depth of a ground hit = h / sin(angle below the horizon) along the ray.
    f = cam.K[0, 0]
    v = 120
    u = np.arange(160)
    ray = np.stack([(u - cam.K[0, 2]) / f, np.full(160, (v - cy) / f), np.ones(160)], axis=1)
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    np.testing.assert_allclose(depth[v], 1.0 / ray[:, 1], rtol=1e-5)


def test_obstacle_occludes_the_road_with_exact_depth():
    """A box standing on the road in front of the camera: its front face is
    labelled obstacle, is not traversable, and its depth is the face's
    distance along each ray."""
    box = synth.Box(x=4.0, y=0.0, sx=0.5, sy=1.0, height=0.6, yaw=0.0)
    scene = synth.Scene(curves=((0.0, 30.0, 0.0),), obstacles=[box], width_variation=0.0)
    cam = synth.default_camera(160, 120, 60.0)
    T = travrs.forward_camera_mount(0.5, math.radians(5.0))
    image, labels, depth = scene.render(cam, T)
    # The front face's centre, x = 3.75, z = 0.3, projects here (OpenCV):
    px, pc = project_world(np.array([[3.75, 0.0, 0.3]]), T, cam)
    u, v = np.rint(px[0]).astype(int)
    assert labels[v, u] == synth.OBSTACLE and not (labels == synth.OBSTACLE)[labels == synth.ROAD].any()
    # Depth over the face: ray parameter to the plane x = 3.75.
    # Pixel rays from OpenCV (independent of the renderer's camera code).
    uu, vv = np.meshgrid(np.arange(160.0), np.arange(120.0))
    xy = cv2.undistortPoints(np.stack([uu.ravel(), vv.ravel()], 1).reshape(-1, 1, 2), np.asarray(cam.K), None)
    rays = np.concatenate([xy.reshape(-1, 2), np.ones((160 * 120, 1))], axis=1)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    d = rays @ T[:3, :3].T
    t_plane = ((3.75 - T[0, 3]) / d[:, 0]).reshape(120, 160)
    hit = T[:3, 3] + t_plane[..., None] * d.reshape(120, 160, 3)
    on_face = (np.abs(hit[..., 1]) < 0.49) & (hit[..., 2] > 0.01) & (hit[..., 2] < 0.59)
    assert on_face.sum() > 100
    assert np.all(labels[on_face] == synth.OBSTACLE)
    np.testing.assert_allclose(depth[on_face], t_plane[on_face], rtol=1e-5)
    # Road pixels behind the box are hidden: none of the ground points just
    # behind the box (x in 4.3..5, |y| < 0.4) is visible.
    behind = synth.Scene(curves=((0.0, 30.0, 0.0),), obstacles=[], width_variation=0.0).render(cam, T)[1]
    hidden = (behind == synth.ROAD) & (labels == synth.OBSTACLE)
    assert hidden.sum() > 20 and not (labels == synth.ROAD)[hidden].any()


def test_cylinder_depth_matches_the_closed_form():
    cyl = synth.Cylinder(x=3.0, y=0.0, radius=0.3, height=1.5)
    scene = synth.Scene(curves=((0.0, 30.0, 0.0),), obstacles=[cyl])
    cam = synth.default_camera(120, 90, 50.0)
    T = travrs.forward_camera_mount(0.6)
    _, labels, depth = scene.render(cam, T)
    # Central column, principal row: the ray along +x hits the cylinder at x = 2.7.
    cx, cy = cam.K[0, 2], cam.K[1, 2]
    u, v = int(round(cx)), int(round(cy))
    ray = np.array([(u - cx) / cam.K[0, 0], (v - cy) / cam.K[1, 1], 1.0])
    ray /= np.linalg.norm(ray)
    d = T[:3, :3] @ ray
    o = T[:3, 3]
    # Solve |o_xy + t d_xy - c|^2 = r^2 for the near root.
    oc = o[:2] - np.array([3.0, 0.0])
    a, b, c = d[:2] @ d[:2], 2 * oc @ d[:2], oc @ oc - 0.09
    t = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert labels[v, u] == synth.OBSTACLE
    assert depth[v, u] == pytest.approx(t, rel=1e-5)


def test_sequence_is_deterministic_and_seeded():
    a = synth.default_sequence(5, width=64, height=48, seed=3)
    b = synth.default_sequence(5, width=64, height=48, seed=3)
    c = synth.default_sequence(5, width=64, height=48, seed=4)
    fa, fb, fc = a[4], b[4], c[4]
    np.testing.assert_array_equal(fa.image, fb.image)
    np.testing.assert_array_equal(fa.mask, fb.mask)
    assert not np.array_equal(fa.image, fc.image)
    # Rendering order does not matter (frames are rendered independently).
    np.testing.assert_array_equal(a[4].image, synth.default_sequence(5, width=64, height=48, seed=3)[4].image)


def test_poses_follow_the_road_at_the_given_spacing():
    seq = synth.default_sequence(120, step=0.1, weave=0.25)
    P = seq.poses
    steps = np.hypot(np.diff(P[:, 0]), np.diff(P[:, 1]))
    np.testing.assert_allclose(steps, 0.1, atol=1e-12)
    c, dc = seq.scene.centreline(P[:, 0])
    # Lateral offset from the centreline at most the weave amplitude.
    assert np.all(np.abs(P[:, 1] - c) * np.cos(np.arctan(dc)) <= 0.25 + 1e-3)
    # Yaw is the direction of travel.
    heading = np.arctan2(np.diff(P[:, 1]), np.diff(P[:, 0]))
    np.testing.assert_allclose(np.angle(np.exp(1j * (P[:-1, 2] - heading))), 0.0, atol=0.03)
    np.testing.assert_allclose(np.diff(seq.stamps), 0.1)
    fr = seq[17]
    np.testing.assert_allclose(fr.T_world_camera, travrs.world_from_base(P[17]) @ seq.T_base_camera)
    assert fr.stamp == seq.stamps[17] and fr.index == 17


def test_default_mount_and_camera():
    """The sequences' camera: 0.8 m up, 0.2 m forward, optical axis 20° below
    the heading; the default camera has the stated field of view."""
    T = synth.default_mount()
    np.testing.assert_allclose(T[:3, 3], [0.2, 0.0, 0.8])
    p = math.radians(20.0)
    np.testing.assert_allclose(T[:3, 2], [math.cos(p), 0.0, -math.sin(p)], atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], [0.0, -1.0, 0.0], atol=1e-12)
    cam = synth.default_camera(320, 240, 70.0)
    # The edge pixel centres' rays (OpenCV) are ±hfov/2 minus half a pixel.
    xy = cv2.undistortPoints(np.array([[[-0.5, 119.5]], [[319.5, 119.5]]]), np.asarray(cam.K), None).reshape(-1, 2)
    np.testing.assert_allclose(np.degrees(np.arctan(xy[:, 0])), [-35.0, 35.0], atol=1e-9)
    fe = synth.default_camera(320, 240, 180.0, model="fisheye")
    assert fe.K[0, 0] == pytest.approx(160.0 / (math.pi / 2))


def test_ground_appearance_changes_along_the_road():
    """The road near the robot is asphalt-grey at the start and gravel-beige
    at the end (mean colours near the materials' base colours)."""
    seq = synth.default_sequence(200, width=160, height=120)
    first, last = seq[0], seq[199]
    near = np.zeros((120, 160), bool)
    near[90:] = True
    m0 = first.image[first.mask & near].mean(axis=0)
    m1 = last.image[last.mask & near].mean(axis=0)
    np.testing.assert_allclose(m0, synth.MATERIALS["asphalt"].base, atol=15)
    np.testing.assert_allclose(m1, synth.MATERIALS["gravel"].base, atol=25)
    assert (first.mask & near).sum() > 0.5 * near.sum()


def test_value_noise_is_bounded_continuous_and_seeded():
    rng = np.random.default_rng(0)
    x = rng.uniform(-300, 300, 20000)
    y = rng.uniform(-300, 300, 20000)
    n = synth.value_noise(x, y, 5)
    assert n.min() >= -1.0 and n.max() <= 1.0 and n.std() > 0.2
    # Equal on lattice points to the lattice values; continuous across cells.
    np.testing.assert_allclose(synth.value_noise(x + 1e-4, y, 5), n, atol=2e-3)
    assert not np.allclose(synth.value_noise(x, y, 6), n)


def test_bad_input_is_rejected_clearly():
    seq = synth.default_sequence(3, width=32, height=24)
    with pytest.raises(ValueError, match="poses"):
        synth.SyntheticSequence(seq.scene, np.array([[0.0, np.nan, 0.0]]), seq.camera, seq.T_base_camera)
    with pytest.raises(ValueError, match="poses"):
        synth.SyntheticSequence(seq.scene, np.zeros((3, 2)), seq.camera, seq.T_base_camera)
    with pytest.raises(ValueError, match="n_frames"):
        synth.default_sequence(0)
    with pytest.raises(ValueError, match="model"):
        synth.default_sequence(2, width=32, height=24, model="omni")[0]
    with pytest.raises(ValueError, match="T_world_camera"):
        seq.scene.render(seq.camera, np.full((4, 4), np.nan))
    with pytest.raises(IndexError):
        seq[3]


def test_sequence_arguments_are_checked():
    # fps=0 gave stamps [nan, inf]; hfov 0 a ZeroDivisionError; width 33.7
    # became 33 with K computed from 33.7; n_frames=True one frame.
    for kw, err, name in [(dict(fps=0.0), ValueError, "fps"), (dict(fps=float("nan")), ValueError, "fps"),
                          (dict(fps=-10.0), ValueError, "fps"), (dict(hfov_deg=0.0), ValueError, "hfov_deg"),
                          (dict(width=33.7), TypeError, "width"), (dict(n_frames=True), TypeError, "n_frames"),
                          (dict(n_frames=2.0), TypeError, "n_frames"), (dict(step=float("inf")), ValueError, "step"),
                          (dict(T_base_camera=np.eye(4) * 2), ValueError, "T_base_camera")]:
        with pytest.raises(err, match=f"^{name}"):
            synth.default_sequence(**{"n_frames": 3, **kw})
    for kw, name in [(dict(length=1.0), "length"), (dict(n_obstacles=-1), "n_obstacles"), (dict(seed=-1), "seed")]:
        with pytest.raises(ValueError, match=f"^{name}"):
            synth.default_scene(**kw)
    seq = synth.default_sequence(3, width=64, height=48)
    with pytest.raises(ValueError, match="^pixels"):
        seq.reference_image(pixels=0)
    with pytest.raises(ValueError, match="^stamps: expected finite times"):
        synth.SyntheticSequence(seq.scene, seq.poses, seq.camera, seq.T_base_camera, stamps=[np.nan, 1.0, 2.0])
