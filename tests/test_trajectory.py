"""TrajectoryMemory and viewpoint selection (TARTS §3.5.1)."""

from __future__ import annotations

import numpy as np
import pytest

import travrs
from _footprint_reference import camera_rotation, footprint_polygons, lattice_points, reference_visible

K = np.array([[400.0, 0, 319.5], [0, 400.0, 239.5], [0, 0, 1]])


def test_conventions_helpers():
    # The example of the conventions: forward, level, 0.5 m up.
    T = travrs.forward_camera_mount(0.5)
    np.testing.assert_array_equal(T[:3, :3], np.column_stack([(0, -1, 0), (0, 0, -1), (1, 0, 0)]))
    np.testing.assert_array_equal(T[:3, 3], (0, 0, 0.5))
    # Composed with a pose, it matches a camera built from its axes.
    pose = (1.0, -2.0, 0.7)
    Twc = travrs.world_from_base(pose) @ travrs.forward_camera_mount(0.8, pitch=0.4)
    np.testing.assert_allclose(Twc[:3, :3], camera_rotation(0.7, 0.4), atol=1e-12)
    np.testing.assert_allclose(Twc[:3, 3], (1.0, -2.0, 0.8), atol=1e-12)
    travrs.check_rigid_transform(Twc)


def feats(v=0.0, shape=(3, 4, 8)):
    return np.full(shape, v, np.float32)


def test_a_node_not_added_still_has_its_arguments_checked():
    # Too close to the last node, add() returned False before looking at them.
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory(max_nodes=5, spacing=1.0)
    T = travrs.forward_camera_mount(0.5)
    assert mem.add((0.0, 0.0, 0.0), T, cam, feats())
    bad_T = T.copy()
    bad_T[0, 0] = np.nan
    for args, err, match in [((bad_T, cam, feats()), ValueError, "T_world_camera"),
                             ((T, "cam", feats()), TypeError, "camera"),
                             ((T, cam, np.ones(5, np.float32)), ValueError, "features")]:
        with pytest.raises(err, match=match):
            mem.add((0.1, 0.0, 0.0), *args)
    assert not mem.add((0.1, 0.0, 0.0), T, cam, feats()) and len(mem) == 1


def test_steps_of_exactly_the_spacing_are_all_stored():
    # 0.1 m steps summed from 0 fall a rounding error short of 0.1 (0.30000000000000004 − 0.2):
    # used directly, the memory stored 66 of 101 such frames.
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory(max_nodes=200, spacing=0.1)
    T = travrs.forward_camera_mount(0.5)
    x, added = 0.0, 0
    for _ in range(101):
        added += mem.add((x, 0.0, 0.0), T, cam, feats())
        x += 0.1
    assert added == 101
    assert not mem.should_add((x - 0.1 + 0.0999, 0.0, 0.0))  # 0.1 mm short is short


def test_fifo_spacing_and_indices():
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory(max_nodes=4, spacing=0.125)
    T = travrs.forward_camera_mount(0.5)
    added = [mem.add((x, 0.0, 0.0), T, cam, feats(x), timestamp=10 + x) for x in [0, 0.0625, 0.125, 0.1875, 0.25, 0.5, 0.625, 0.75]]
    assert added == [True, False, True, False, True, True, True, True]
    assert len(mem) == 4 and mem.next_index == 6
    assert [n.index for n in mem] == [2, 3, 4, 5]
    assert [n.pose[0] for n in mem] == [0.25, 0.5, 0.625, 0.75]
    assert mem.latest.timestamp == 10.75 and mem[0].index == 2
    assert mem.add((0.75, 0.0, 0.0), T, cam, feats(), force=True) and mem.latest.index == 6
    # Stored features: memory dtype, a read-only copy.
    f = feats(1.5)
    mem.add((2.0, 0.0, 0.0), T, cam, f)
    f[:] = 0
    assert mem.latest.features.dtype == np.float16 and (mem.latest.features == 1.5).all()
    with pytest.raises(ValueError):
        mem.latest.features[0, 0, 0] = 1
    mem.clear()
    assert len(mem) == 0 and mem.next_index == 8 and mem.latest is None


@pytest.mark.parametrize("dtype, per_map", [("float16", 40 * 30 * 384 * 2), ("float32", 40 * 30 * 384 * 4)])
def test_memory_figures(dtype, per_map):
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory(30, 0.1, dtype=dtype)
    T = travrs.forward_camera_mount(0.5)
    grid = np.zeros((30, 40, 384), np.float32)  # h×w×D: 40×30 patches of 384
    for i in range(35):
        mem.add((0.1 * i, 0.0, 0.0), T, cam, grid, force=True)
    assert len(mem) == 30
    geometry = 30 * (3 + 16) * 8
    assert mem.nbytes == 30 * per_map + geometry
    if dtype == "float32":
        assert per_map == 1_843_200  # the paper's 1.84 MB per map, 55.3 MB for 30


def test_add_rejects_bad_input():
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory()
    T = travrs.forward_camera_mount(0.5)
    with pytest.raises(ValueError, match="^pose: expected finite"):
        mem.add((0.0, np.nan, 0.0), T, cam, feats())
    with pytest.raises(ValueError, match="^pose: expected"):
        mem.add((0.0, 0.0), T, cam, feats())
    bad = T.copy()
    bad[:3, :3] *= 2
    with pytest.raises(ValueError, match="^T_world_camera: the rotation block is not orthonormal"):
        mem.add((0.0, 0.0, 0.0), bad, cam, feats())
    with pytest.raises(TypeError, match="^camera"):
        mem.add((0.0, 0.0, 0.0), T, "cam", feats())
    with pytest.raises(ValueError, match="^features: expected a non-empty h×w×D"):
        mem.add((0.0, 0.0, 0.0), T, cam, np.zeros((3, 4)))
    with pytest.raises(ValueError, match="beyond float16"):
        mem.add((0.0, 0.0, 0.0), T, cam, feats(1e6))
    with pytest.raises(ValueError, match="^features: expected finite"):
        mem.add((0.0, 0.0, 0.0), T, cam, feats(np.nan))
    assert len(mem) == 0
    for kw, match in [({"max_nodes": 0}, "max_nodes"), ({"spacing": -1}, "spacing"), ({"dtype": "float64"}, "dtype")]:
        with pytest.raises(ValueError, match=match):
            travrs.TrajectoryMemory(**kw)


def test_recent_path():
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory(max_nodes=50, spacing=0.1)
    assert mem.recent_path(0.5)[0].shape == (0, 3)
    T = travrs.forward_camera_mount(0.5)
    for i in range(20):
        mem.add((0.125 * i, 0.0, 0.0), T, cam, feats())
    path, first = mem.recent_path(0.5)
    assert first == 15 and path.shape == (5, 3)
    np.testing.assert_array_equal(path[:, 0], 0.125 * np.arange(15, 20))


def drive(mem, cam, mount, poses):
    for p in poses:
        mem.add(p, travrs.world_from_base(p) @ mount, cam, feats())


def brute_force(mem, path, width, length, older_than, rho, min_distance):
    """The selection rule, by OpenCV visibility over the test's own lattice."""
    polys = footprint_polygons(path, width, length)
    pts = lattice_points(polys, width / 8)
    centre = pts.mean(0)
    best = None
    for n in mem:
        if n.index >= older_than:
            continue
        d = float(np.hypot(*(n.T_world_camera[:2, 3] - centre)))
        if d < min_distance:
            continue
        c = n.camera
        D = c.distortion if c.distortion.size else None
        frac = reference_visible(c.K, D, c.model, c.width, c.height, n.T_world_camera, pts).mean()
        if frac >= rho and (best is None or (d, -n.index) < (best[0], -best[1].index)):
            best = (d, n, frac)
    return best


@pytest.mark.parametrize("lens", ["pinhole", "plumb_bob", "fisheye"])
def test_selection_matches_brute_force(lens):
    rng = np.random.default_rng(3)
    if lens == "fisheye":
        cam = travrs.Camera(np.array([[250.0, 0, 319.5], [0, 250.0, 239.5], [0, 0, 1]]), 640, 480, [0.03, -0.01, 0.002, -0.0005], "fisheye")
    else:
        cam = travrs.Camera(K, 640, 480, [-0.2, 0.04, 0.001, 0.0, 0.0] if lens == "plumb_bob" else None)
    mount = travrs.forward_camera_mount(0.6, pitch=0.45, x=0.2)
    for trial in range(4):
        mem = travrs.TrajectoryMemory(max_nodes=150, spacing=0.1)
        # A curving drive of ~12 m.
        s = np.linspace(0, 12, 241)
        kappa = rng.uniform(-0.15, 0.15)
        yaw = kappa * s
        xy = np.cumsum(np.stack([np.cos(yaw), np.sin(yaw)], 1) * 0.05, 0)
        poses = np.column_stack([xy, yaw])
        drive(mem, cam, mount, poses)
        path, first = mem.recent_path(0.5)
        for rule, dmin in [("nearest", 0.0), ("authors", 1.0)]:
            got = mem.select_viewpoint(path, 0.5, 0.3, older_than=first, rule=rule)
            want = brute_force(mem, path, 0.5, 0.3, first, 0.95, dmin)
            assert want is not None
            assert got is not None and got.node.index == want[1].index, (rule, got, want[0], want[1].index)
            assert got.visible_fraction == pytest.approx(want[2], abs=1e-12)
            assert got.distance == pytest.approx(want[0], abs=1e-9)
        # The nearest rule gives the closer (finer) view.
        near = mem.select_viewpoint(path, 0.5, 0.3, older_than=first)
        auth = mem.select_viewpoint(path, 0.5, 0.3, older_than=first, rule="authors")
        assert near.distance <= auth.distance and auth.distance >= 1.0


def test_selection_none_and_errors():
    cam = travrs.Camera(K, 640, 480)
    mem = travrs.TrajectoryMemory()
    path = np.array([[1.0, 0, 0], [1.5, 0, 0]])
    assert mem.select_viewpoint(path, 0.5, older_than=10) is None  # empty memory
    drive(mem, cam, travrs.forward_camera_mount(0.6, 0.45), [(0.1 * i, 0.0, 0.0) for i in range(10)])
    assert mem.select_viewpoint(path, 0.5, older_than=0) is None  # nothing older
    behind = np.array([[-5.0, 0, 0], [-4.5, 0, 0]])
    assert mem.select_viewpoint(behind, 0.5, older_than=10) is None  # nobody sees it
    assert mem.select_viewpoint(path, 0.5, older_than=10, min_distance=100.0) is None
    with pytest.raises(ValueError, match="^rule"):
        mem.select_viewpoint(path, 0.5, older_than=10, rule="best")
    with pytest.raises(TypeError, match="^older_than"):
        mem.select_viewpoint(path, 0.5, older_than=1.5)
    with pytest.raises(ValueError, match="^rho"):
        mem.select_viewpoint(path, 0.5, older_than=10, rho=1.5)
    with pytest.raises(ValueError, match="^min_distance"):
        mem.select_viewpoint(path, 0.5, older_than=10, min_distance=-1.0)
    with pytest.raises(ValueError, match="^width"):
        mem.select_viewpoint(path, 0.0, older_than=10)
    with pytest.raises(ValueError, match="^path: pose 0"):
        mem.select_viewpoint([[np.nan, 0, 0]], 0.5, older_than=10)


def test_low_level_select_viewpoint_checks_lists():
    cam = travrs.Camera(K, 640, 480)
    T = np.stack([travrs.forward_camera_mount(0.5)] * 2)
    path = [[1.0, 0, 0], [1.5, 0, 0]]
    with pytest.raises(ValueError, match="^T_world_cameras: expected"):
        travrs._core.select_viewpoint([cam], T, [0], path, 0.5, older_than=5)
    with pytest.raises(ValueError, match="^indices"):
        travrs._core.select_viewpoint([cam, cam], T, [0], path, 0.5, older_than=5)
    bad = T.copy()
    bad[1, 3] = [0, 0, 1, 1]
    with pytest.raises(ValueError, match=r"^T_world_cameras\[1\]: last row"):
        travrs._core.select_viewpoint([cam, cam], bad, [0, 1], path, 0.5, older_than=5)


def test_forward_camera_mount_rejects_non_numbers():
    for kw in (dict(height=float("nan")), dict(pitch=float("inf")), dict(yaw="x"), dict(x=None)):
        name = next(iter(kw))
        args = dict(height=1.0)
        args.update(kw)
        with pytest.raises((TypeError, ValueError), match=f"^{name}: expected"):
            travrs.forward_camera_mount(**args)


def test_memory_add_and_select_check_their_arguments():
    cam = travrs.Camera([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]], 64, 48)
    T = travrs.world_from_base([0.0, 0.0, 0.0]) @ travrs.forward_camera_mount(0.5, 0.3)
    f = np.zeros((3, 4, 2), np.float32)
    mem = travrs.TrajectoryMemory(5, 0.1)
    with pytest.raises(TypeError, match="^force: expected True or False"):
        mem.add((0, 0, 0), T, cam, f, force="no")  # "no" used to force the add
    with pytest.raises(TypeError, match="^timestamp: expected a number"):
        mem.add((0, 0, 0), T, cam, f, timestamp="abc")
    assert mem.add((0, 0, 0), T, cam, f, timestamp=1.5) and len(mem) == 1
    path = np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0]])
    a = mem.select_viewpoint(path, 0.4, older_than=10)
    for huge in (2**70, -2**70):  # OverflowError before
        b = mem.select_viewpoint(path, 0.4, older_than=huge)
        assert (a is None) == (b is None) if huge > 0 else b is None
