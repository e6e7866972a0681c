"""travrs.OnlineAdapter: the TARTS §3.5 loop, checked update by update against
a NumPy re-derivation (ray-cast footprint mask, block majority, masked mean,
EMA) and end to end on synthetic sequences and bags."""

from __future__ import annotations

import math
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

import travrs
from travrs import synth

needs_tarts = pytest.mark.skipif(not hasattr(travrs, "PrototypeSegmenter"),
                                 reason="needs travrs.PrototypeSegmenter (branch tarts, not merged yet)")


class RecordingSegmenter:
    """The segmenter interface with transparent features: patch (i, j) of
    frame n holds (i, j, 1, n); update() is the EMA of the interface and
    records its arguments."""

    def __init__(self, grid=(15, 20), prototype=(1.0, 2.0, 3.0, 4.0)):
        self.grid = grid
        self.frames = 0
        self._p = np.asarray(prototype, np.float64)
        self.calls = []

    @property
    def prototype(self):
        return self._p.astype(np.float32)

    def segment(self, image):
        h, w = self.grid
        ii, jj = np.mgrid[0:h, 0:w]
        F = np.stack([ii, jj, np.ones_like(ii), np.full_like(ii, self.frames)], axis=-1).astype(np.float32)
        self.frames += 1
        return SimpleNamespace(features=F, mask=np.zeros(image.shape[:2], bool))

    def update(self, feature, momentum=0.9):
        f = np.asarray(feature, np.float64)
        new = momentum * self._p + (1 - momentum) * f
        change = float(np.linalg.norm(new - self._p))
        self.calls.append((f.copy(), momentum, self._p.copy()))
        self._p = new
        return change


def straight_sequence(n=60, width=320, height=240, pitch=25.0, yaw_deg=0.0, step=0.1):
    """Straight road along +x (y = 0), poses every ``step`` m, yaw 0."""
    scene = synth.Scene(curves=((0.0, 30.0, 0.0),), obstacles=[], width_variation=0.0)
    poses = np.stack([np.arange(n) * step, np.zeros(n), np.zeros(n)], axis=1)
    cam = synth.default_camera(width, height, 70.0)
    T = travrs.forward_camera_mount(0.8, math.radians(pitch), x=0.2, yaw=math.radians(yaw_deg))
    return synth.SyntheticSequence(scene, poses, cam, T)


def reference_mask(spec, T_world_camera, x0, x1, half_width):
    """Pixels whose centre's ray (cv2.undistortPoints) hits the ground inside
    the rectangle x0 <= x <= x1, |y| <= half_width: the footprint of a
    straight path along x (an independent ray-cast reference)."""
    uu, vv = np.meshgrid(np.arange(spec.width, dtype=np.float64), np.arange(spec.height, dtype=np.float64))
    px = np.stack([uu.ravel(), vv.ravel()], axis=1).reshape(-1, 1, 2)
    xy = cv2.undistortPoints(px, np.asarray(spec.K), None).reshape(-1, 2)
    rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ T_world_camera[:3, :3].T
    o = T_world_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[2] / rays[:, 2]
    hit = o[None, :2] + t[:, None] * rays[:, :2]
    inside = (t > 0) & (hit[:, 0] >= x0) & (hit[:, 0] <= x1) & (np.abs(hit[:, 1]) <= half_width)
    return inside.reshape(spec.height, spec.width)


def reference_visibility(spec, T_world_camera, x0, x1, half_width, s):
    """Share of the lattice points ((i+½)s, (j+½)s) inside the rectangle that
    project (cv2.projectPoints) into the image in front of the camera."""
    xs = (np.arange(math.floor(x0 / s), math.ceil(x1 / s)) + 0.5) * s
    ys = (np.arange(math.floor(-half_width / s), math.ceil(half_width / s)) + 0.5) * s
    X, Y = np.meshgrid(xs[(xs >= x0) & (xs <= x1)], ys[np.abs(ys) <= half_width])
    P = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    T_cw = np.linalg.inv(T_world_camera)
    pc = P @ T_cw[:3, :3].T + T_cw[:3, 3]
    uv = cv2.projectPoints(P.reshape(-1, 1, 3), cv2.Rodrigues(T_cw[:3, :3])[0], T_cw[:3, 3], np.asarray(spec.K), None)[0]
    uv = uv.reshape(-1, 2)
    ok = (pc[:, 2] > 0) & (uv[:, 0] >= -0.5) & (uv[:, 0] < spec.width - 0.5) & (uv[:, 1] >= -0.5) & (
        uv[:, 1] < spec.height - 0.5)
    return ok.mean()


def drive(adapter, seq, frames=None):
    out = []
    for k in range(len(seq)) if frames is None else frames:
        f = seq[k]
        out.append(adapter.step(f.image, f.pose, stamp=f.stamp))
    return out


def test_each_update_matches_a_numpy_rederivation():
    seq = straight_sequence(40)
    cam = seq.camera
    seg = RecordingSegmenter()
    width = 0.6
    ad = travrs.OnlineAdapter(seg, seq.T_base_camera, width, 0.0, camera=cam, feature_dtype="float32")
    # The frames held by the memory before each step (node stamps → frames).
    held = []
    for k in range(len(seq)):
        held.append([int(round((n.timestamp - seq.stamps[0]) * 10)) for n in ad.memory])
        f = seq[k]
        ad.step(f.image, f.pose, stamp=f.stamp)
    # Due every 0.5 m: steps 5, 10, 15, ... (0.1 m per frame).
    assert [u.step for u in ad.updates] == [5, 10, 15, 20, 25, 30, 35]
    assert not ad.updates[0].applied and "older than the footprint" in ad.updates[0].reason
    applied = ad.applied
    assert len(applied) >= 4 and len(seg.calls) == len(applied)
    p = np.array([1.0, 2.0, 3.0, 4.0])
    for u, (f, m, p_before) in zip(applied, seg.calls):
        x1 = u.step * 0.1
        x0 = x1 - 0.5
        # The chosen node: the nearest (= newest, on a straight path) node
        # older than the footprint's start whose view sees >= 95 % of it.
        older = [n for n in held[u.step] if n < round(x0 / 0.1)]
        vis = {n: reference_visibility(seq.camera, seq.T_world_camera(n), x0, x1, width / 2, width / 8) for n in older}
        frame = max(n for n in older if vis[n] >= 0.95)
        assert int(round((u.node_stamp - seq.stamps[0]) * 10)) == frame
        assert u.visible_fraction == pytest.approx(vis[frame], abs=0.02)
        # f_new: the features of that frame (4th component = frame number)
        # averaged over the patches the footprint covers by majority.
        mask = reference_mask(seq.camera, seq.T_world_camera(frame), x0, x1, width / 2)
        cover = mask.reshape(15, 16, 20, 16).mean(axis=(1, 3))
        assert not np.any(np.abs(cover - 0.5) < 0.02), "ambiguous patch; choose another geometry"
        pm = cover > 0.5
        ii, jj = np.nonzero(pm)
        np.testing.assert_allclose(f, [ii.mean(), jj.mean(), 1.0, frame], atol=1e-5)
        assert u.patches == pm.sum()
        assert abs(u.mask_pixels - mask.sum()) <= 0.01 * mask.sum() + 20
        # The EMA of eq. 5 with α = 0.9.
        assert m == 0.9
        np.testing.assert_allclose(p_before, p)
        p = 0.9 * p + 0.1 * f
        assert u.change == pytest.approx(np.linalg.norm(0.1 * (f - p_before)), rel=1e-6)
    np.testing.assert_allclose(seg.prototype, p, rtol=1e-6)


def test_authors_rule_and_l2_normalisation():
    seq = straight_sequence(40)
    cam = seq.camera
    seg = RecordingSegmenter()
    ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.6, 0.0, camera=cam, viewpoint="authors", normalize="l2")
    drive(ad, seq)
    applied = ad.applied
    assert applied
    for u in applied:
        assert u.distance >= 1.0
    # Direction after each update = α p̂ + (1 − α) f̂ (the authors' EMA on unit vectors).
    q = np.array([1.0, 2.0, 3.0, 4.0])
    q /= np.linalg.norm(q)
    for u, (f, m, p_before) in zip(applied, seg.calls):
        fhat = f / np.linalg.norm(f)  # f was passed scaled by |p|; its direction is f_new's
        target = 0.9 * q + 0.1 * fhat
        assert u.change == pytest.approx(np.linalg.norm(target - q), rel=1e-5)
        q = target / np.linalg.norm(target)
    got = seg.prototype / np.linalg.norm(seg.prototype)
    np.testing.assert_allclose(got, q, atol=1e-6)
    # The default nearest rule picks nodes nearer than 1 m when they see it.
    seg2 = RecordingSegmenter()
    ad2 = travrs.OnlineAdapter(seg2, seq.T_base_camera, 0.6, 0.0, camera=cam)
    drive(ad2, seq)
    assert min(u.distance for u in ad2.applied) < min(u.distance for u in applied)


def test_nodes_are_stored_every_spacing_and_capped():
    # Steps of 1/8 m (exact in binary: the memory compares distances with
    # spacing exactly, so 0.1 m steps would sometimes fall 1 ulp short).
    seq = straight_sequence(50, step=0.125)
    ad = travrs.OnlineAdapter(RecordingSegmenter(), seq.T_base_camera, 0.6, 0.3, camera=seq.camera,
                              max_nodes=12, spacing=0.25)
    drive(ad, seq)
    nodes = ad.memory.nodes
    assert len(nodes) == 12
    xs = np.array([n.pose[0] for n in nodes])
    np.testing.assert_allclose(np.diff(xs), 0.25, atol=1e-12)
    assert xs[-1] == seq.poses[-1, 0] - 0.125  # frame 49 is 0.125 m after frame 48's node
    # Updates every 0.5 m = 4 frames.
    assert [u.step for u in ad.updates][:3] == [4, 8, 12]
    # 0.1 m frames (0.1 is not exact in binary: sums and differences fall an
    # ulp short) are all stored with spacing 0.1.
    for seq in (straight_sequence(20), synth.default_sequence(20, width=64, height=48)):
        ad = travrs.OnlineAdapter(RecordingSegmenter(), seq.T_base_camera, 0.6, 0.0, camera=seq.camera)
        drive(ad, seq)
        assert len(ad.memory) == 20
    assert nodes[-1].features.dtype == np.float16


def test_camera_looking_away_logs_why_nothing_was_updated():
    """A camera pointing backwards never sees the path ahead from older
    views: every due update is skipped, with the best visible share."""
    seq = straight_sequence(30, yaw_deg=180.0)
    seg = RecordingSegmenter()
    ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.6, 0.0, camera=seq.camera)
    drive(ad, seq)
    assert ad.updates and not ad.applied and not seg.calls
    later = ad.updates[1:]
    assert all(u.reason.startswith("no view sees >= 0.95 of the footprint") for u in later)
    assert all(u.visible_fraction == 0.0 and u.node is None for u in later)


def test_bad_poses_and_inputs():
    seq = straight_sequence(20)
    cam = seq.camera
    seg = RecordingSegmenter()
    ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.6, 0.0, camera=cam)
    img = seq[0].image
    ad.step(img, (0.0, 0.0, 0.0))
    ad.step(img, (0.1, float("nan"), 0.0))
    assert ad.updates[-1].reason.startswith("pose is not finite") and not ad.updates[-1].applied
    assert len(ad.memory) == 1
    ad.step(img, (5.0, 0.0, 0.0))  # 5 m from nothing: a new path, no jump logged
    ad.step(img, (5.1, 0.0, 0.0))
    ad.step(img, (9.0, 0.0, 0.0))
    assert "pose jumped 3.90 m" in ad.updates[-1].reason
    # Beyond the footprint's ±1e9 m: stored, such poses made every later
    # update raise ("path: pose 1 is [1000000000.1, ...]").
    stored = len(ad.memory)
    for i in range(6):
        ad.step(img, (1e9 + 0.1 * i, 0.0, 0.0))
    assert len(ad.memory) == stored + 1  # 1e9 itself is within bounds
    assert ad.updates[-1].reason.startswith("pose [1000000000.5, 0.0, 0.0] is beyond ±1e+09 m")
    ad.step(img, (9.1, 0.0, 0.0))
    ad.step(img, (9.2, 0.0, 0.0))
    with pytest.raises(ValueError, match="pose: expected"):
        ad.step(img, (1.0, 2.0))
    with pytest.raises(ValueError, match="camera: no camera"):
        travrs.OnlineAdapter(seg, seq.T_base_camera, 0.6, 0.0).step(img, (0, 0, 0))
    # A camera that is not one failed later with an AttributeError naming nothing.
    with pytest.raises(TypeError, match="camera: expected a travrs.Camera, got str"):
        travrs.OnlineAdapter(seg, seq.T_base_camera, 0.6, 0.0, camera="cam")
    with pytest.raises(TypeError, match="camera: expected a travrs.Camera, got dict"):
        ad.step(img, (9.1, 0.0, 0.0), camera={})
    with pytest.raises(ValueError, match="calibrated for 320×240"):
        ad.step(img[:100], (9.1, 0.0, 0.0))
    for kw, msg in [(dict(width=0.0), "width"), (dict(length=-1.0), "length"), (dict(update_every=0), "update_every"),
                    (dict(momentum=1.5), "momentum"), (dict(rho=2.0), "rho"), (dict(viewpoint="far"), "viewpoint"),
                    (dict(normalize="l1"), "normalize"), (dict(majority=1.0), "majority")]:
        args = dict(width=0.6, length=0.0)
        args.update(kw)
        with pytest.raises(ValueError, match=msg):
            travrs.OnlineAdapter(seg, seq.T_base_camera, **args, camera=cam)
    for kw, msg in [(dict(momentum=None), "momentum"), (dict(rho="x"), "rho"), (dict(width="0.6"), "width")]:
        args = dict(width=0.6, length=0.0)
        args.update(kw)
        with pytest.raises(TypeError, match=f"^{msg}: expected a number"):
            travrs.OnlineAdapter(seg, seq.T_base_camera, **args, camera=cam)
    with pytest.raises(ValueError, match="^feature_dtype: expected 'float16' or 'float32'"):
        travrs.OnlineAdapter(seg, seq.T_base_camera, 0.6, 0.0, camera=cam, feature_dtype="int8")
    with pytest.raises(TypeError, match="^pose: expected"):
        ad.step(img, "abc")
    with pytest.raises(ValueError, match="T_base_camera"):
        travrs.OnlineAdapter(seg, np.eye(4) * 2, 0.6, 0.0)
    with pytest.raises(TypeError, match="segmenter"):
        travrs.OnlineAdapter(object(), seq.T_base_camera, 0.6, 0.0)


# --------------------------------------------------------------------------
# End to end: a real segmenter on a sequence whose road changes appearance
# --------------------------------------------------------------------------


def make_segmenter(reference):
    kw = {}
    if not hasattr(travrs._core, "segment_frame"):  # until travrs.slic is in the build
        from skimage.segmentation import slic

        kw["superpixels"] = lambda img: slic(img, n_segments=400, compactness=30, start_label=0).astype(np.int32)
    return travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(16), reference, **kw)


@pytest.fixture(scope="module")
def changing_road():
    """200 frames (20 m) at 160×120; the road turns from asphalt to gravel
    4–7 m in, so that the second half is gravel seen after 3 m of updates."""
    scene = synth.default_scene(0, length=32.0, transition=(4.0, 7.0))
    seq = synth.default_sequence(200, width=160, height=120, scene=scene)
    return seq, list(seq)


def iou(pred, gt):
    return (pred & gt).sum() / max(1, (pred | gt).sum())


@needs_tarts
def test_adaptation_raises_second_half_iou(changing_road):
    """HandcraftedBackbone, reference = the asphalt under the start: without
    adaptation the gravel half is lost; with it the prototype follows the
    road (TARTS vs TARTS- of Table 1, on synthetic data)."""
    seq, frames = changing_road
    cam = seq.camera
    ref = seq.reference_image()
    half = len(frames) // 2
    fixed = make_segmenter(ref)
    base = np.mean([iou(fixed.segment(f.image).mask, f.mask) for f in frames[half:]])
    scores = {}
    for name, kw in (("paper", {}), ("authors", dict(normalize="l2", viewpoint="authors"))):
        seg = make_segmenter(ref)
        ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.5, 0.0, camera=cam, **kw)
        res = [ad.step(f.image, f.pose, stamp=f.stamp) for f in frames]
        scores[name] = np.mean([iou(r.mask, f.mask) for r, f in zip(res[half:], frames[half:])])
        assert len(ad.applied) >= 10
        assert all(u.patches > 0 and u.visible_fraction >= 0.95 for u in ad.applied)
    # Deterministic (seeded scene, deterministic SLIC); the margin guards the effect.
    assert scores["paper"] > base + 0.03, (base, scores)
    assert scores["authors"] > base + 0.03, (base, scores)


@needs_tarts
@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_adapter_on_bags_matches_the_direct_run(tmp_path, changing_road, kind):
    """The same frames through a bag (rgb8 images, odometry, CameraInfo,
    static TF) give the same updates as driving on the sequence directly."""
    pytest.importorskip("rosbags")
    import bag_helpers as bh
    from travrs import rosbag

    seq, frames = changing_road
    frames = frames[:50]
    path = bh.write_bag(tmp_path / "run", frames, kind, T_base_camera=seq.T_base_camera)
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, base_frame="base_footprint")
    ref = seq.reference_image()
    runs = []
    for source in ("direct", "bag"):
        seg = make_segmenter(ref)
        if source == "direct":
            ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.5, 0.0, camera=seq.camera)
            for f in frames:
                ad.step(f.image, f.pose, stamp=f.stamp)
        else:
            ad = travrs.OnlineAdapter(seg, bag.T_base_camera, 0.5, 0.0)
            for f in bag:
                ad.step(f.image, f.pose, camera=f.camera, stamp=f.stamp)
        runs.append((ad, seg))
    (a, sa), (b, sb) = runs
    assert len(a.applied) >= 4
    assert [(u.step, u.node, u.applied, u.patches) for u in a.updates] == [
        (u.step, u.node, u.applied, u.patches) for u in b.updates]
    np.testing.assert_allclose(sb.prototype, sa.prototype, rtol=1e-5, atol=1e-6)


def test_the_log_is_bounded_and_counts_everything():
    # Hours of frames with unusable poses log one entry each: the log keeps
    # the last log_size, the counters all of them.
    seq = straight_sequence(2, width=64, height=48)
    ad = travrs.OnlineAdapter(RecordingSegmenter(), seq.T_base_camera, 0.6, 0.0, camera=seq.camera, log_size=5)
    img = seq[0].image
    for k in range(40):
        ad.step(img, (0.0, float("nan"), 0.0), stamp=float(k))
        assert 5 <= len(ad.updates) <= 6 or len(ad.updates) == k + 1  # cut back to 5 at 6 (1.25 × 5, at least one more)
    assert ad.logged == 40 and ad.applied_count == 0
    assert [u.step for u in ad.updates][-5:] == list(range(35, 40)) and ad.updates[0].step >= 34
    assert "updates=0/40" in repr(ad)
    with pytest.raises(ValueError, match="log_size"):
        travrs.OnlineAdapter(RecordingSegmenter(), seq.T_base_camera, 0.6, 0.0, camera=seq.camera, log_size=0)


def test_standing_still_keeps_the_path_bounded(monkeypatch):
    # A parked robot with a running camera: poses jitter by 0.1 mm, no update
    # is ever due, and the path since the last update must not grow forever.
    import travrs.adapter as adapter_module

    monkeypatch.setattr(adapter_module, "MAX_PATH_POSES", 16, raising=False)
    seq = straight_sequence(2, width=64, height=48)
    ad = travrs.OnlineAdapter(RecordingSegmenter(), seq.T_base_camera, 0.6, 0.0, camera=seq.camera)
    img = seq[0].image
    for k in range(100):
        ad.step(img, (1e-4 * (k % 3), 0.0, 0.0))
    assert 2 <= len(ad._path) <= 16
    assert np.array_equal(ad._path[0], [0.0, 0.0, 0.0]) and np.array_equal(ad._path[-1], [1e-4 * (99 % 3), 0, 0])
