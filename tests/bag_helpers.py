"""Writes small ROS 1 / ROS 2 bags from a synthetic sequence with rosbags'
own writers (test helper; no travrs code is used to build the messages)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

IMAGE_TOPIC = "/camera/color/image_raw"
COMPRESSED_TOPIC = "/camera/color/image_raw/compressed"
INFO_TOPIC = "/camera/color/camera_info"
ODOM_TOPIC = "/odom"

# The optical frame in its camera_link (x forward, y left, z up): columns
# x_opt = -y_link, y_opt = -z_link, z_opt = x_link.
R_LINK_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def tf_chain(T_base_camera: np.ndarray, base_link_height: float = 0.1) -> List[tuple]:
    """Static transforms (parent, child, 4×4) base_footprint → base_link →
    camera_link → camera_color_optical_frame whose composition is
    ``T_base_camera`` (which must have the optical axes of a camera_link
    rotation times R_LINK_OPTICAL)."""
    T_fp_bl = np.eye(4)
    T_fp_bl[2, 3] = base_link_height
    T_cl_opt = np.eye(4)
    T_cl_opt[:3, :3] = R_LINK_OPTICAL
    # T_bl_cl = T_fp_bl^-1 · T_base_camera · T_cl_opt^-1
    T_bl_cl = np.linalg.inv(T_fp_bl) @ T_base_camera @ np.linalg.inv(T_cl_opt)
    return [
        ("base_footprint", "base_link", T_fp_bl),
        ("base_link", "camera_link", T_bl_cl),
        ("camera_link", "camera_color_optical_frame", T_cl_opt),
    ]


def typestore(kind: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if kind == "ros1":
        ts = get_typestore(Stores.ROS1_NOETIC)
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
        return ts
    return get_typestore(Stores.ROS2_HUMBLE)


def write_bag(
    path: Path,
    frames: Sequence,
    kind: str = "ros1",
    encoding: str = "rgb8",
    compressed: Optional[str] = None,
    T_base_camera: np.ndarray = np.eye(4),
    odom_child: str = "base_link",
    with_info: bool = True,
    with_tf: bool = True,
    odom_per_frame: int = 2,
    odom_offset: float = 0.0,
    nan_odometry_at: Sequence[int] = (),
    row_padding: int = 0,
    fps: float = 10.0,
) -> Path:
    """Writes ``frames`` (travrs.synth.Frame) to a bag.

    kind: "ros1" (``path`` + .bag), "sqlite3" or "mcap" (ROS 2 directories).
    Odometry: ``odom_per_frame`` messages per frame interval from the first
    frame's stamp + ``odom_offset``, poses interpolated linearly in time
    between frames (yaw on the shorter arc, clamped at the ends); messages at
    ``nan_odometry_at`` indices get NaN positions. Camera info with each image. Images: raw
    ``encoding`` or, with ``compressed`` ("jpeg"/"png"), CompressedImage.
    """
    ts = typestore(kind)
    T = ts.types
    Time = T["builtin_interfaces/msg/Time"]

    def header(stamp: float, frame: str):
        sec = int(math.floor(stamp))
        nsec = int(round((stamp - sec) * 1e9))
        if nsec >= 1_000_000_000:
            sec, nsec = sec + 1, nsec - 1_000_000_000
        if kind == "ros1":
            return T["std_msgs/msg/Header"](seq=0, stamp=Time(sec=sec, nanosec=nsec), frame_id=frame)
        return T["std_msgs/msg/Header"](stamp=Time(sec=sec, nanosec=nsec), frame_id=frame)

    def ns(stamp: float) -> int:
        return int(round(stamp * 1e9))

    def vec3(x, y, z):
        return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def quat(R):
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        return T["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w))

    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        path = path.with_suffix(".bag")
        writer = Writer(path)
        ser = ts.serialize_ros1
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9 if kind == "mcap" else 8, storage_plugin=plugin)
        ser = ts.serialize_cdr

    msgs: List[tuple] = []  # (log ns, topic, message, type)
    if with_tf:
        trs = []
        for parent, child, M in tf_chain(T_base_camera):
            trs.append(T["geometry_msgs/msg/TransformStamped"](
                header=header(frames[0].stamp - 0.5, parent), child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](translation=vec3(*M[:3, 3]), rotation=quat(M[:3, :3]))))
        msgs.append((ns(frames[0].stamp - 0.5), "/tf_static", T["tf2_msgs/msg/TFMessage"](transforms=trs),
                     "tf2_msgs/msg/TFMessage"))

    # Odometry: the frame poses interpolated linearly in time (yaw on the
    # shorter arc) at odom_per_frame messages per frame interval.
    poses = np.array([f.pose for f in frames])
    stamps = np.array([f.stamp for f in frames])
    n_odo = (len(frames) - 1) * odom_per_frame + 1
    for k in range(n_odo):
        t = stamps[0] + odom_offset + k / (fps * odom_per_frame)
        u = np.clip((t - stamps[0]) * fps, 0.0, len(frames) - 1.0)
        i = min(int(math.floor(u)), len(frames) - 2) if len(frames) > 1 else 0
        j = min(i + 1, len(frames) - 1)
        s = u - i
        dyaw = math.remainder(poses[j, 2] - poses[i, 2], 2 * math.pi)
        x, y = poses[i, :2] + s * (poses[j, :2] - poses[i, :2])
        yaw = poses[i, 2] + s * dyaw
        if k in nan_odometry_at:
            x = float("nan")
        cov = np.zeros(36)
        odom = T["nav_msgs/msg/Odometry"](
            header=header(t, "odom"), child_frame_id=odom_child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                    orientation=quat(Rotation.from_euler("z", yaw).as_matrix())),
                covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=vec3(0, 0, 0), angular=vec3(0, 0, 0)), covariance=cov))
        msgs.append((ns(t), ODOM_TOPIC, odom, "nav_msgs/msg/Odometry"))

    for f in frames:
        hdr = header(f.stamp, "camera_color_optical_frame")
        if with_info:
            cam = f.camera
            K = np.asarray(cam.K, np.float64).reshape(3, 3)
            D = np.asarray(cam.distortion, np.float64)
            model = "equidistant" if cam.model == "fisheye" else ("plumb_bob" if len(D) <= 5 else "rational_polynomial")
            if model == "plumb_bob":
                D = np.concatenate([D, np.zeros(5 - len(D))])
            P = np.zeros((3, 4))
            P[:3, :3] = K
            fields: Dict[str, object] = dict(
                header=hdr, height=cam.height, width=cam.width, distortion_model=model,
                binning_x=0, binning_y=0,
                roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                         do_rectify=False))
            names = ("D", "K", "R", "P") if kind == "ros1" else ("d", "k", "r", "p")
            fields.update(zip(names, (D, K.ravel(), np.eye(3).ravel(), P.ravel())))
            msgs.append((ns(f.stamp), INFO_TOPIC, T["sensor_msgs/msg/CameraInfo"](**fields),
                         "sensor_msgs/msg/CameraInfo"))
        if compressed:
            ok, buf = cv2.imencode("." + ("jpg" if compressed == "jpeg" else compressed), f.image[:, :, ::-1])
            assert ok
            img = T["sensor_msgs/msg/CompressedImage"](header=hdr, format=f"rgb8; {compressed} compressed bgr8",
                                                       data=buf.ravel())
            msgs.append((ns(f.stamp), COMPRESSED_TOPIC, img, "sensor_msgs/msg/CompressedImage"))
        else:
            data, step = encode_raw(f.image, encoding, row_padding)
            img = T["sensor_msgs/msg/Image"](header=hdr, height=f.image.shape[0], width=f.image.shape[1],
                                             encoding=encoding, is_bigendian=0, step=step, data=data)
            msgs.append((ns(f.stamp), IMAGE_TOPIC, img, "sensor_msgs/msg/Image"))

    msgs.sort(key=lambda m: m[0])
    with writer:
        conns = {}
        for _, topic, _, msgtype in msgs:
            if topic not in conns:
                kw = {"latching": 1} if (kind == "ros1" and topic == "/tf_static") else {}
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts, **kw)
        for t, topic, msg, msgtype in msgs:
            writer.write(conns[topic], t, ser(msg, msgtype))
    return path


def encode_raw(rgb: np.ndarray, encoding: str, row_padding: int = 0):
    """Raw sensor_msgs/Image bytes of an RGB image in ``encoding`` (NumPy
    only), and the row step."""
    h, w, _ = rgb.shape
    if encoding == "rgb8":
        a = rgb
    elif encoding == "bgr8":
        a = rgb[:, :, ::-1]
    elif encoding == "rgba8":
        a = np.concatenate([rgb, np.full((h, w, 1), 255, np.uint8)], axis=2)
    elif encoding == "bgra8":
        a = np.concatenate([rgb[:, :, ::-1], np.full((h, w, 1), 255, np.uint8)], axis=2)
    elif encoding == "mono8":
        a = rgb[:, :, 1:2]
    elif encoding == "mono16":
        a = (rgb[:, :, 1:2].astype(np.uint16) * 257).view(np.uint8).reshape(h, w, 2)
    elif encoding == "rgb16":
        a = (rgb.astype(np.uint16) * 257).view(np.uint8).reshape(h, w, 6)
    elif encoding == "bayer_rggb8":
        m = np.empty((h, w), np.uint8)
        m[0::2, 0::2] = rgb[0::2, 0::2, 0]
        m[0::2, 1::2] = rgb[0::2, 1::2, 1]
        m[1::2, 0::2] = rgb[1::2, 0::2, 1]
        m[1::2, 1::2] = rgb[1::2, 1::2, 2]
        a = m[:, :, None]
    else:
        # Unknown to this helper: send the RGB bytes under that name.
        a = rgb
    a = np.ascontiguousarray(a).reshape(h, -1)
    if row_padding:
        a = np.concatenate([a, np.zeros((h, row_padding), np.uint8)], axis=1)
    return a.ravel().copy(), a.shape[1]
