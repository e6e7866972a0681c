"""travrs.rosbag: frames from ROS 1 and ROS 2 (sqlite3, mcap) bags written by
rosbags' own writers from a synthetic sequence (tests/bag_helpers.py)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("rosbags")

import travrs  # noqa: E402
from travrs import rosbag, synth  # noqa: E402

import bag_helpers as bh  # noqa: E402

KINDS = ["ros1", "sqlite3", "mcap"]


@pytest.fixture(scope="module")
def seq():
    return synth.default_sequence(12, width=64, height=48, distortion=(-0.1, 0.01, 0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def frames(seq):
    return list(seq)


@pytest.fixture
def camera_class():
    return travrs.Camera


def write(tmp_path, frames, seq, kind, **kw):
    return bh.write_bag(tmp_path / f"bag_{kind}", frames, kind, T_base_camera=seq.T_base_camera, **kw)


@pytest.mark.parametrize("kind", KINDS)
def test_frames_round_trip_through_each_bag_generation(tmp_path, seq, frames, kind):
    """Images, poses, cameras and T_world_camera come back as written; the
    extrinsic is composed from the three static transforms."""
    path = write(tmp_path, frames, seq, kind)
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, base_frame="base_footprint")
    np.testing.assert_allclose(bag.T_base_camera, seq.T_base_camera, atol=1e-9)
    out = bag.frames()
    assert len(out) == len(frames) and not bag.skipped
    for f, g in zip(frames, out):
        np.testing.assert_array_equal(g.image, f.image)
        np.testing.assert_allclose(g.pose, f.pose, atol=1e-9)
        np.testing.assert_allclose(g.T_world_camera, f.T_world_camera, atol=1e-9)
        assert g.stamp == pytest.approx(f.stamp, abs=1e-9)
        assert g.pose_match == "exact"
        np.testing.assert_allclose(g.camera.K, np.asarray(f.camera.K))
        assert (g.camera.width, g.camera.height) == (64, 48)
    # One camera object for the unchanged calibration.
    assert len({id(g.camera) for g in out}) == 1


def test_odometry_child_frame_is_the_default_base(tmp_path, seq, frames):
    path = write(tmp_path, frames[:3], seq, "ros1", odom_child="base_footprint")
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC)
    assert bag.base_frame == "base_footprint" and bag.camera_frame == "camera_color_optical_frame"
    np.testing.assert_allclose(bag.T_base_camera, seq.T_base_camera, atol=1e-9)
    # Starting from the elevated base_link instead gives the camera 0.1 m lower.
    bag2 = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, base_frame="base_link")
    np.testing.assert_allclose(bag2.T_base_camera[2, 3], seq.T_base_camera[2, 3] - 0.1, atol=1e-9)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8", "mono16", "rgb16", "bayer_rggb8"])
def test_image_encodings(tmp_path, seq, frames, encoding):
    path = write(tmp_path, frames[:2], seq, "sqlite3", encoding=encoding, row_padding=3)
    out = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC).frames()
    ref = frames[1].image
    got = out[1].image
    assert got.shape == ref.shape and got.dtype == np.uint8
    if encoding.startswith("mono"):
        np.testing.assert_array_equal(got, np.repeat(ref[:, :, 1:2], 3, axis=2))
    elif encoding.startswith("bayer"):
        # Bilinear demosaicing (interior pixels): the sampled values are the
        # originals (R at even/even, B at odd/odd for RGGB) and green at a red
        # site is the mean of its four green neighbours.
        assert np.all(got[2:-2:2, 2:-2:2, 0] == ref[2:-2:2, 2:-2:2, 0])
        assert np.all(got[3:-2:2, 3:-2:2, 2] == ref[3:-2:2, 3:-2:2, 2])
        g = ref[:, :, 1].astype(float)
        mean4 = (g[1:-3:2, 2:-2:2] + g[3:-1:2, 2:-2:2] + g[2:-2:2, 1:-3:2] + g[2:-2:2, 3:-1:2]) / 4
        assert np.abs(got[2:-2:2, 2:-2:2, 1] - mean4).max() <= 1.0
    else:
        np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_compressed_images(tmp_path, seq, frames, kind, fmt):
    path = write(tmp_path, frames[:3], seq, kind, compressed=fmt)
    out = rosbag.BagSequence(path, bh.COMPRESSED_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC).frames()
    assert len(out) == 3
    diff = np.abs(out[2].image.astype(int) - frames[2].image.astype(int))
    if fmt == "png":
        assert diff.max() == 0
    else:
        assert diff.mean() < 6  # JPEG is lossy; channel order must be right


def test_decode_image_big_endian_16_bit():
    v = np.array([[0, 257 * 7], [65535, 257 * 200]], np.uint16)
    msg = SimpleNamespace(encoding="mono16", height=2, width=2, step=4, is_bigendian=1,
                          data=v.astype(">u2").tobytes())
    np.testing.assert_array_equal(rosbag.decode_image(msg)[:, :, 0], [[0, 7], [255, 200]])


def test_pose_interpolation_between_odometry_messages(tmp_path, seq, frames):
    """Odometry offset by a quarter of a frame interval: image stamps fall
    between messages and the pose is interpolated (here, as the messages lie
    on straight segments between frame poses, exactly the frame pose)."""
    path = write(tmp_path, frames, seq, "ros1", odom_per_frame=2, odom_offset=-0.025)
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, base_frame="base_footprint")
    out = bag.frames()
    inner = [g for g in out if 0 < g.index < len(frames) - 1]
    assert inner and all(g.pose_match == "interpolated" for g in inner)
    # At frame i the bracketing messages are at t_i - 0.025 (on segment i-1 → i,
    # at s = 0.75) and t_i + 0.025 (segment i → i+1, s = 0.25 … of the messages'
    # own interpolation); compare with a NumPy reimplementation.
    P = np.array([f.pose for f in frames])
    for g in inner:
        i = g.index
        a = P[i - 1] + 0.75 * (P[i] - P[i - 1])
        b = P[i] + 0.25 * (P[i + 1] - P[i])
        expect = 0.5 * (a + b)
        np.testing.assert_allclose(g.pose[:2], expect[:2], atol=1e-9)
        assert math.remainder(g.pose[2] - expect[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_interpolate_pose_rules():
    st = np.array([0, 1_000_000_000], np.int64)
    P = np.array([[0.0, 0.0, 3.1], [1.0, 2.0, -3.1]])
    p, how = rosbag.interpolate_pose(st, P, 250_000_000, max_gap=1.0)
    assert how == "interpolated"
    np.testing.assert_allclose(p[:2], [0.25, 0.5])
    # The shorter arc through ±π: 3.1 + 0.25 · (2π − 6.2).
    assert p[2] == pytest.approx(math.remainder(3.1 + 0.25 * (2 * math.pi - 6.2), 2 * math.pi))
    # Gap too long: nearest within tolerance, else none with the reason.
    p, how = rosbag.interpolate_pose(st, P, 20_000_000, max_gap=0.5, tolerance=0.05)
    assert how == "nearest" and p[0] == 0.0
    p, how = rosbag.interpolate_pose(st, P, 500_000_000, max_gap=0.5, tolerance=0.05)
    assert p is None and "max_gap" in how
    p, how = rosbag.interpolate_pose(st, P, 1_100_000_000, tolerance=0.05)
    assert p is None and "nearest 0.100 s" in how
    # The yaw lies in (-π, π]: a heading of exactly -π comes back as π.
    p, how = rosbag.interpolate_pose(np.array([0, 10]), np.array([[0.0, 0, -math.pi], [0.0, 0, -math.pi]]), 5)
    assert how == "interpolated" and p[2] == math.pi
    p, how = rosbag.interpolate_pose(st, P, 1_030_000_000, tolerance=0.05)
    assert how == "nearest" and p[0] == 1.0


def test_frames_without_odometry_are_skipped_with_the_reason(tmp_path, seq, frames):
    """Odometry that starts late: the first frames have no pose."""
    path = write(tmp_path, frames[:6], seq, "sqlite3", odom_offset=0.35, odom_per_frame=1)
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, tolerance=0.02)
    out = bag.frames()
    assert [s.index for s in bag.skipped] == [0, 1, 2, 3]
    assert all("no odometry within 0.02 s" in s.reason for s in bag.skipped)
    assert [g.index for g in out] == [4, 5]


def test_nan_odometry_messages_are_dropped(tmp_path, seq, frames):
    path = write(tmp_path, frames[:5], seq, "ros1", odom_per_frame=2, nan_odometry_at=[4])
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, base_frame="base_footprint",
                             tolerance=0.01)
    assert bag.bad_odometry == 1
    out = bag.frames()
    assert all(np.all(np.isfinite(g.pose)) for g in out)
    # Frame 2's own message (index 4) was NaN: its neighbours (0.05 s away on
    # each side, half-way along the segments 1→2 and 2→3) bracket it within
    # max_gap, and the pose is their mean.
    g2 = [g for g in out if g.index == 2][0]
    assert g2.pose_match == "interpolated"
    P = np.array([f.pose for f in frames])
    np.testing.assert_allclose(g2.pose[:2], (0.25 * P[1] + 0.5 * P[2] + 0.25 * P[3])[:2], atol=1e-9)


def test_user_camera_and_extrinsic(tmp_path, seq, frames, camera_class):
    path = write(tmp_path, frames[:2], seq, "mcap", with_info=False, with_tf=False)
    cam = camera_class(np.asarray(frames[0].camera.K), 64, 48)
    T = np.eye(4)
    T[2, 3] = 1.0
    out = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, camera=cam, T_base_camera=T).frames()
    assert out[0].camera is cam
    np.testing.assert_allclose(out[1].T_world_camera, travrs.world_from_base(frames[1].pose) @ T, atol=1e-9)
    with pytest.raises(ValueError, match="calibrated for 80×60"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, camera=camera_class(np.eye(3), 80, 60),
                           T_base_camera=T).frames()


def test_missing_topics_are_named_with_the_topics_present(tmp_path, seq, frames):
    path = write(tmp_path, frames[:2], seq, "ros1")
    with pytest.raises(ValueError, match=r"'/front/image'.*topics in the bag: .*/camera/color/image_raw \(sensor_msgs"):
        rosbag.BagSequence(path, "/front/image", bh.ODOM_TOPIC, bh.INFO_TOPIC)
    with pytest.raises(ValueError, match="odometry_topic: topic '/odometry/filtered'"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, "/odometry/filtered", bh.INFO_TOPIC)
    with pytest.raises(ValueError, match="carries nav_msgs/msg/Odometry, expected sensor_msgs/msg/Image"):
        rosbag.BagSequence(path, bh.ODOM_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC)
    assert rosbag.list_topics(path)[bh.IMAGE_TOPIC] == ("sensor_msgs/msg/Image", 2)


def test_missing_camera_info_or_extrinsic(tmp_path, seq, frames):
    path = write(tmp_path, frames[:2], seq, "sqlite3", with_info=False, with_tf=False)
    with pytest.raises(ValueError, match="no camera given and no camera_info_topic"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC)
    with pytest.raises(ValueError, match="camera_info_topic: topic '/camera/color/camera_info' is not in"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC)
    with pytest.raises(ValueError, match="no static transforms on '/tf_static'"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, camera=travrs.Camera(np.eye(3), 64, 48))
    (tmp_path / "b").mkdir()
    path2 = write(tmp_path / "b", frames[:2], seq, "ros1")
    with pytest.raises(ValueError, match="camera frame 'cam_optical' is not in the static transforms"):
        rosbag.BagSequence(path2, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, camera_frame="cam_optical")


def test_unknown_encoding_is_a_clear_error(tmp_path, seq, frames):
    path = write(tmp_path, frames[:2], seq, "ros1", encoding="32FC1")
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC)
    with pytest.raises(ValueError, match=r"encoding '32FC1' is not supported \(a depth.*supported: rgb8, bgr8"):
        bag.frames()
    with pytest.raises(ValueError, match="expected step >= 12"):
        rosbag.decode_image(SimpleNamespace(encoding="rgb8", height=2, width=4, step=12, is_bigendian=0,
                                            data=bytes(20)))
    with pytest.raises(ValueError, match="compressedDepth"):
        rosbag.decode_image(SimpleNamespace(format="16UC1; compressedDepth png", data=b"\x00"))
    with pytest.raises(ValueError, match="cannot decode"):
        rosbag.decode_image(SimpleNamespace(format="jpeg", data=b"not a jpeg"))


def test_compressed_images_are_read_in_the_order_their_format_states():
    """compressed_image_transport converts colour to its TARGET (bgr8) before
    compressing, but compresses a Bayer mosaic, or (ROS 2's TIFF) colour with
    no TARGET, in the original encoding's order. The format used to be
    ignored: mosaics came back grey, such RGB data with red and blue swapped."""
    import cv2

    rgb = np.zeros((8, 10, 3), np.uint8)
    rgb[...] = (200, 100, 30)
    mosaic = np.zeros((8, 10), np.uint8)  # RGGB: R at even rows and columns, B at odd ones
    mosaic[0::2, 0::2], mosaic[1::2, 1::2] = 200, 30
    mosaic[0::2, 1::2] = mosaic[1::2, 0::2] = 100
    raw = rosbag.decode_image(SimpleNamespace(encoding="bayer_rggb8", height=8, width=10, step=10, is_bigendian=0,
                                              data=mosaic.tobytes()))
    def enc(ext, a):
        return cv2.imencode(ext, a)[1].tobytes()

    cases = [
        ("bayer_rggb8; png compressed ", enc(".png", mosaic), raw),  # ROS 1 and ROS 2
        ("bayer_rggb8; jpeg compressed bayer_rggb8", enc(".png", mosaic), raw),  # ROS 2 jpeg_compress_bayer
        ("rgb8; tiff compressed ", enc(".tiff", rgb), rgb),  # ROS 2 TIFF: RGB memory order kept
        ("rgb8; jpeg compressed bgr8", enc(".png", rgb[:, :, ::-1]), rgb),  # colour: converted to bgr8 first
        ("png", enc(".png", rgb[:, :, ::-1]), rgb),  # an old ROS 1 format: BGR
        ("mono8; png compressed mono8", enc(".png", mosaic), np.repeat(mosaic[:, :, None], 3, axis=2)),
    ]
    for fmt, data, want in cases:
        got = rosbag.decode_image(SimpleNamespace(format=fmt, data=data))
        np.testing.assert_array_equal(got, want, err_msg=fmt)
    assert raw[3:5, 3:5].reshape(-1, 3).tolist() == [[200, 100, 30]] * 4  # the reference: the raw mosaic's colour


def test_quaternion_matrix_matches_scipy(rng):
    from scipy.spatial.transform import Rotation

    q = rng.normal(size=(20, 4))
    for v in q:
        np.testing.assert_allclose(rosbag.quaternion_matrix(*v), Rotation.from_quat(v).as_matrix(), atol=1e-12)
    with pytest.raises(ValueError, match="quaternion"):
        rosbag.quaternion_matrix(0, 0, 0, 0)


def test_missing_rosbags_gives_the_install_hint(monkeypatch, tmp_path):
    import sys

    for name in ("rosbags", "rosbags.highlevel", "rosbags.typesys"):
        monkeypatch.setitem(sys.modules, name, None)  # makes `import rosbags...` raise ImportError
    with pytest.raises(ImportError, match=r"pip install travrs\[rosbag\]"):
        rosbag.list_topics(tmp_path)


def _changing_camera_info_bag(path):
    """A ROS 1 bag of three 1-s frames of one sensor (64×48, fx 100, c (31.5, 23.5)): the full
    image, a 32×24 ROI at (16, 12), and 2×2 binning (32×24 too, same principal point as the ROI)."""
    from rosbags.rosbag1 import Writer

    ts = bh.typestore("ros1")
    T = ts.types

    def hdr(t, frame):
        return T["std_msgs/msg/Header"](seq=0, stamp=T["builtin_interfaces/msg/Time"](sec=t, nanosec=0), frame_id=frame)

    vec = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    cov = np.zeros(36)
    pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                       orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    K = np.array([100.0, 0, 31.5, 0, 100.0, 23.5, 0, 0, 1])
    with Writer(path) as w:
        ci = w.add_connection("/info", "sensor_msgs/msg/CameraInfo", typestore=ts)
        im = w.add_connection("/img", "sensor_msgs/msg/Image", typestore=ts)
        od = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for t, roi, binning in [(10, (0, 0, 0, 0), 0), (11, (16, 12, 32, 24), 0), (12, (0, 0, 0, 0), 2)]:
            odom = T["nav_msgs/msg/Odometry"](
                header=hdr(t, "odom"), child_frame_id="base",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](linear=vec, angular=vec),
                                                                 covariance=cov))
            w.write(od, t * 10**9, ts.serialize_ros1(odom, "nav_msgs/msg/Odometry"))
            info = T["sensor_msgs/msg/CameraInfo"](
                header=hdr(t, "cam"), height=48, width=64, distortion_model="plumb_bob", D=np.zeros(5), K=K,
                R=np.eye(3).ravel(), P=np.zeros(12), binning_x=binning, binning_y=binning,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=roi[0], y_offset=roi[1], width=roi[2], height=roi[3],
                                                         do_rectify=False))
            w.write(ci, t * 10**9, ts.serialize_ros1(info, "sensor_msgs/msg/CameraInfo"))
            ww, hh = (64, 48) if t == 10 else (32, 24)
            img = T["sensor_msgs/msg/Image"](header=hdr(t, "cam"), height=hh, width=ww, encoding="rgb8", is_bigendian=0,
                                             step=ww * 3, data=np.zeros(hh * ww * 3, np.uint8))
            w.write(im, t * 10**9, ts.serialize_ros1(img, "sensor_msgs/msg/Image"))
    return path


def test_camera_info_changing_roi_or_binning_gives_new_cameras(tmp_path):
    """The camera cache keys on the ROI and the binning too, not only size, model, K and D."""
    path = _changing_camera_info_bag(tmp_path / "roi.bag")
    out = rosbag.BagSequence(path, "/img", "/odom", "/info", T_base_camera=np.eye(4)).frames()
    assert [f.image.shape[:2] for f in out] == [(48, 64), (24, 32), (24, 32)]
    full, roi, binned = (f.camera for f in out)
    assert (full.width, full.height, roi.width, roi.height, binned.width, binned.height) == (64, 48, 32, 24, 32, 24)
    np.testing.assert_allclose(roi.K, [[100, 0, 15.5], [0, 100, 11.5], [0, 0, 1]])
    np.testing.assert_allclose(binned.K, [[50, 0, 15.5], [0, 50, 11.5], [0, 0, 1]])


def test_decode_image_odd_width_yuv422_is_a_value_error():
    for enc in ("uyvy", "yuv422", "yuyv", "yuv422_yuy2"):
        with pytest.raises(ValueError, match=rf"Image \({enc}, 3×1\): YUV 4:2:2 needs an even width"):
            rosbag.decode_image(SimpleNamespace(encoding=enc, height=1, width=3, step=6, is_bigendian=0, data=bytes(6)))
    assert rosbag.decode_image(SimpleNamespace(encoding="uyvy", height=1, width=2, step=4, is_bigendian=0,
                                               data=bytes(4))).shape == (1, 2, 3)


def test_decode_image_compressed_bomb_is_a_value_error():
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    bomb = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 100000, 100000, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\x00" * 10)) + chunk(b"IEND", b""))
    with pytest.raises(ValueError, match="CompressedImage format 'png': OpenCV cannot decode"):
        rosbag.decode_image(SimpleNamespace(format="png", data=bomb))


def test_unreadable_bags_are_value_errors_naming_the_path(tmp_path, seq, frames):
    import shutil

    bad = []
    for name, data in [("empty.bag", b""), ("text.txt", b"hello"), ("magic.bag", b"#ROSBAG V2.0\n" + bytes(100)),
                       ("random.bag", bytes(range(256)) * 10)]:
        (tmp_path / name).write_bytes(data)
        bad.append(tmp_path / name)
    ros1 = write(tmp_path, frames[:3], seq, "ros1")
    raw = ros1.read_bytes()
    (tmp_path / "truncated.bag").write_bytes(raw[: len(raw) // 2])
    bad.append(tmp_path / "truncated.bag")
    sqlite = write(tmp_path, frames[:3], seq, "sqlite3")
    mcap = write(tmp_path, frames[:3], seq, "mcap")
    for src, name, damage in [
        (sqlite, "corrupt_db3", lambda d: [f.write_bytes(b"garbage" * 100) for f in d.glob("*.db3")]),
        (sqlite, "bad_metadata", lambda d: (d / "metadata.yaml").write_text("::: not yaml [")),
        (mcap, "truncated_mcap", lambda d: [f.write_bytes(f.read_bytes()[: f.stat().st_size // 2]) for f in d.glob("*.mcap")]),
    ]:
        shutil.copytree(src, tmp_path / name)
        damage(tmp_path / name)
        bad.append(tmp_path / name)
    for p in bad:
        for call in (lambda: rosbag.list_topics(p), lambda: rosbag.BagSequence(p, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC)):
            with pytest.raises(ValueError, match="not a ROS bag that rosbags can read") as info:
                call()
            msg = str(info.value)
            assert msg.startswith(f"{p}: ") and "\n" not in msg, msg
    with pytest.raises(FileNotFoundError):
        rosbag.list_topics(tmp_path / "nope.bag")


def test_damaged_message_while_reading_is_a_value_error(tmp_path, seq, frames):
    """A bag whose index opens but one of whose images does not deserialize."""
    path = write(tmp_path, frames[:3], seq, "ros1")
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC)
    assert len(bag.frames()) == 3
    data = bytearray(path.read_bytes())
    i = data.find(b"rgb8")  # the first image's encoding, after its uint32 length
    data[i - 4:i] = (2**31 - 1).to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"bag_ros1\.bag: not a ROS bag that rosbags can read \(.*string length"):
        bag.frames()  # reads the bag again


def test_bag_sequence_checks_the_camera_and_the_extrinsic(tmp_path, seq, frames):
    path = write(tmp_path, frames[:2], seq, "ros1")
    with pytest.raises(TypeError, match="camera: expected a travrs.Camera, got 5"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, camera=5, T_base_camera=np.eye(4))
    for T, match in [(np.eye(4) * 2, "last row"), (np.diag([1.0, 2.0, 1.0, 1.0]), "T_base_camera"),
                     (np.eye(3), "T_base_camera"), (np.diag([1.0, 1.0, -1.0, 1.0]), "T_base_camera")]:
        with pytest.raises(ValueError, match=match):
            rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, T_base_camera=T)
    with pytest.raises(TypeError, match="tolerance: expected a number"):
        rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, tolerance="x")
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.0, 0.5]
    bag = rosbag.BagSequence(path, bh.IMAGE_TOPIC, bh.ODOM_TOPIC, bh.INFO_TOPIC, T_base_camera=T)
    np.testing.assert_array_equal(bag.T_base_camera, T)


@pytest.mark.parametrize("kind", KINDS)
def test_topic_rate_is_one_over_the_median_interval_of_the_first_messages(tmp_path, seq, frames, kind):
    """Images at 10 a second and odometry at 20 (as written); a single
    /tf_static message and an absent topic have no rate. A camera that
    dropped frames 3-5 keeps its rate: the median of 8 intervals of 0.1 s
    and one of 0.4 s is 0.1 s."""
    path = write(tmp_path, frames, seq, kind)
    assert rosbag.topic_rate(path, bh.IMAGE_TOPIC) == pytest.approx(10.0, rel=1e-6)
    assert rosbag.topic_rate(path, bh.ODOM_TOPIC) == pytest.approx(20.0, rel=1e-6)
    assert rosbag.topic_rate(path, "/tf_static") is None
    assert rosbag.topic_rate(path, "/not/there") is None
    (tmp_path / "gap").mkdir()
    gap = write(tmp_path / "gap", frames[:3] + frames[6:], seq, kind)
    assert rosbag.topic_rate(gap, bh.IMAGE_TOPIC) == pytest.approx(10.0, rel=1e-6)
    # Only the first messages are read: 3 of them span 0.2 s.
    assert rosbag.topic_rate(path, bh.IMAGE_TOPIC, messages=3) == pytest.approx(10.0, rel=1e-6)


def test_a_bag_of_one_image_has_no_rate(tmp_path, seq, frames):
    path = write(tmp_path, frames[:1], seq, "ros1", with_tf=False)
    assert rosbag.list_topics(path)[bh.IMAGE_TOPIC][1] == 1 and rosbag.topic_rate(path, bh.IMAGE_TOPIC) is None


def test_messages_of_a_topic_not_in_the_bag_are_none(tmp_path, seq, frames):
    # Given no connection, rosbags' reader yields every topic's messages.
    path = write(tmp_path, frames[:2], seq, "ros1")
    with rosbag._open_bag(path) as reader:
        assert list(rosbag._messages(reader, path, ["/not/there"])) == []
        assert len(list(rosbag._messages(reader, path, [bh.IMAGE_TOPIC]))) == 2
