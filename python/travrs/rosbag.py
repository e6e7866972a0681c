"""Frames from ROS bags: images, odometry poses, cameras and the extrinsic.

Reads ROS 1 ``.bag`` files and ROS 2 bags (sqlite3 or mcap storage) with the
pure-Python `rosbags <https://gitlab.com/ternaris/rosbags>`_ package — no ROS
installation. ``rosbags`` is an optional dependency
(``pip install travrs[rosbag]``), imported when a bag is opened.

What is read:

* images: ``sensor_msgs/Image`` (encodings :data:`IMAGE_ENCODINGS`: rgb8,
  bgr8, rgba8, bgra8, mono8, mono16, the 16-bit colour variants, the four
  8-bit Bayer patterns and the two YUV 4:2:2 packings) or
  ``sensor_msgs/CompressedImage`` (JPEG, PNG …, anything ``cv2.imdecode``
  reads; ``compressedDepth`` is refused), always returned as H×W×3 uint8 RGB
  (16-bit values scaled by 255/65535);
* poses: ``nav_msgs/Odometry`` — the pose of ``child_frame_id`` in the
  odometry frame, reduced to the planar ``(x, y, yaw)`` of the conventions
  (``docs/footprint.md``): z, roll and pitch are dropped;
* cameras: ``sensor_msgs/CameraInfo`` → :class:`travrs.Camera` (or a camera
  given by the user);
* the extrinsic ``T_base_camera``: composed from the static transforms on
  ``/tf_static`` along the chain base frame → camera optical frame (the
  image's ``header.frame_id``), or given by the user.

Time matching (all on ``header.stamp``; a zero header stamp falls back to
the bag's receive time):

* pose: the odometry messages just before and just after the image stamp,
  if they are at most ``max_gap`` seconds apart, interpolated linearly in
  time (x, y linearly, yaw along the shorter arc); otherwise the nearest
  odometry message if it is within ``tolerance`` seconds; otherwise the frame
  is skipped and the reason recorded in :attr:`BagSequence.skipped`;
* camera info: the message nearest in time (calibrations rarely change; a
  camera is built once per distinct calibration);
* static transforms: all of them, regardless of time.
"""

from __future__ import annotations

import math
import statistics
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Collection, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from ._args import real
from ._messages import one_line
from .io import to_8bit

__all__ = [
    "BagFrame",
    "BagSequence",
    "SkippedFrame",
    "IMAGE_ENCODINGS",
    "decode_image",
    "interpolate_pose",
    "list_topics",
    "read_frames",
    "topic_rate",
    "transform_matrix",
]

PathLike = Union[str, Path]

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
TF_TYPE = "tf2_msgs/msg/TFMessage"

# encoding -> (channels, bytes per channel)
_RAW = {
    "rgb8": (3, 1), "bgr8": (3, 1), "rgba8": (4, 1), "bgra8": (4, 1), "mono8": (1, 1), "8UC1": (1, 1),
    "rgb16": (3, 2), "bgr16": (3, 2), "rgba16": (4, 2), "bgra16": (4, 2), "mono16": (1, 2),
    "bayer_rggb8": (1, 1), "bayer_bggr8": (1, 1), "bayer_gbrg8": (1, 1), "bayer_grbg8": (1, 1),
    "yuv422": (2, 1), "uyvy": (2, 1), "yuv422_yuy2": (2, 1), "yuyv": (2, 1),
}
IMAGE_ENCODINGS: Tuple[str, ...] = tuple(_RAW)


def _bayer_codes() -> Dict[str, int]:
    import cv2

    # ROS names the pattern from the top-left pixel; OpenCV from the second row's second pixel.
    return {"bayer_rggb8": cv2.COLOR_BayerBG2RGB, "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
            "bayer_gbrg8": cv2.COLOR_BayerGR2RGB, "bayer_grbg8": cv2.COLOR_BayerGB2RGB}


def _rosbags() -> Any:
    try:
        import rosbags.highlevel  # noqa: F401
        import rosbags.typesys  # noqa: F401
    except ImportError as e:
        raise ImportError(
            "reading ROS bags needs the 'rosbags' package (Python >= 3.10): pip install travrs[rosbag]  (or: pip install rosbags)"
        ) from e
    import rosbags

    return rosbags


# --------------------------------------------------------------------------
# Messages → arrays
# --------------------------------------------------------------------------


def _stamp_ns(msg: Any) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(getattr(st, "nanosec", getattr(st, "nsec", 0)))


def _strip(frame: str) -> str:
    return frame.lstrip("/")


def quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """The rotation matrix of the quaternion (x, y, z, w), normalised."""
    q = np.array([x, y, z, w], np.float64)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-9:
        raise ValueError(f"quaternion: expected a finite non-zero quaternion, got {q.tolist()}")
    x, y, z, w = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def transform_matrix(transform: Any) -> np.ndarray:
    """4×4 matrix of a ``geometry_msgs/Transform`` (child → parent)."""
    t, r = transform.translation, transform.rotation
    T = np.eye(4)
    T[:3, :3] = quaternion_matrix(r.x, r.y, r.z, r.w)
    T[:3, 3] = [t.x, t.y, t.z]
    if not np.all(np.isfinite(T)):
        raise ValueError(f"transform: expected finite values, got translation {T[:3, 3].tolist()}")
    return T


def _planar_pose(pose: Any) -> np.ndarray:
    """(x, y, yaw) of a ``geometry_msgs/Pose``: yaw = the heading of the
    rotated x axis projected on the ground plane."""
    p, q = pose.position, pose.orientation
    R = quaternion_matrix(q.x, q.y, q.z, q.w)
    return np.array([p.x, p.y, math.atan2(R[1, 0], R[0, 0])])


def decode_image(msg: Any) -> np.ndarray:
    """An ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` message as
    an H×W×3 uint8 RGB array.

    Raw images honour ``step`` (row padding) and ``is_bigendian``; 16-bit
    values are scaled to 8 bits (v · 255 / 65535, rounded); grey images are
    repeated on three channels; alpha is dropped; Bayer images are
    demosaiced (OpenCV's bilinear demosaicing) and YUV 4:2:2 converted with
    OpenCV's BT.601 formulas. Compressed images are read in the pixel order
    their ``format`` states (``"rgb8; jpeg compressed bgr8"``: BGR; a
    mosaic ``"bayer_rggb8; png compressed "``: demosaiced; no target,
    ``"rgb8; tiff compressed "``: RGB), as ``compressed_image_transport``
    writes and reads it.

    Raises:
        ValueError: an unsupported encoding (the message lists the supported
            ones), a data buffer shorter than ``step · height``, an odd width
            for YUV 4:2:2, a ``compressedDepth`` image or compressed data
            OpenCV cannot decode.
    """
    import cv2

    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        fmt = str(msg.format)
        if "compresseddepth" in fmt.lower():
            raise ValueError(f"CompressedImage format {fmt!r}: depth images are not camera images")
        buf = np.frombuffer(bytes(msg.data), np.uint8)
        try:
            img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
        except cv2.error:  # e.g. a header declaring more pixels than OpenCV accepts
            img = None
        if img is None:
            raise ValueError(f"CompressedImage format {fmt!r}: OpenCV cannot decode its {buf.size} bytes")
        if img.dtype == np.uint16:
            img = to_8bit(img)
        order = _compressed_order(fmt)
        if img.ndim == 2 or img.shape[2] == 1:
            img = img.reshape(img.shape[0], img.shape[1])
            code = _bayer_codes().get(order)
            if code is not None:  # a mosaic compressed as it was (compressed_image_transport does so)
                return cv2.cvtColor(img, code)
            return np.repeat(img[:, :, None], 3, axis=2)
        if order.startswith("rgb"):  # compressed in the camera's RGB order, not converted to BGR first
            return np.ascontiguousarray(img[:, :, :3])
        return np.ascontiguousarray(cv2.cvtColor(img, cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB))

    enc = str(msg.encoding)
    if enc not in _RAW:
        hint = " (a depth or single-channel 16-bit image?)" if enc in ("16UC1", "32FC1", "16SC1") else ""
        raise ValueError(
            f"Image encoding {enc!r} is not supported{hint}; supported: {', '.join(IMAGE_ENCODINGS)}"
        )
    ch, nb = _RAW[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    row = w * ch * nb
    if h <= 0 or w <= 0:
        raise ValueError(f"Image: expected a non-empty image, got {w}×{h}")
    if step < row or data.size < step * (h - 1) + row:
        raise ValueError(
            f"Image ({enc}, {w}×{h}): expected step >= {row} and at least {step * (h - 1) + row} bytes, "
            f"got step {step} and {data.size} bytes"
        )
    if enc in ("yuv422", "uyvy", "yuv422_yuy2", "yuyv") and w % 2:
        raise ValueError(f"Image ({enc}, {w}×{h}): YUV 4:2:2 needs an even width (pixel pairs share U and V)")
    rows = np.lib.stride_tricks.as_strided(data, shape=(h, row), strides=(step, 1))
    if nb == 2:
        dt = np.dtype(">u2" if msg.is_bigendian else "<u2")
        img = to_8bit(np.ascontiguousarray(rows).view(dt).reshape(h, w, ch).astype(np.uint16))
    else:
        img = np.ascontiguousarray(rows).reshape(h, w, ch)
    code = _bayer_codes().get(enc)
    if code is not None:
        return cv2.cvtColor(img[:, :, 0], code)
    if enc in ("yuv422", "uyvy"):
        return cv2.cvtColor(img, cv2.COLOR_YUV2RGB_UYVY)
    if enc in ("yuv422_yuy2", "yuyv"):
        return cv2.cvtColor(img, cv2.COLOR_YUV2RGB_YUY2)
    if ch == 1:
        return np.repeat(img, 3, axis=2)
    if enc.startswith("bgr"):
        img = img[:, :, 2::-1]
    return np.ascontiguousarray(img[:, :, :3])


def _compressed_order(fmt: str) -> str:
    """The order of the pixels a CompressedImage's data decodes to, from its
    ``format``, as ``compressed_image_transport`` writes it:
    ``"ENCODING; jpeg compressed TARGET"``. The publisher converts the image
    to TARGET before compressing (``bgr8`` for colour); with no TARGET
    (ROS 2's TIFF; a Bayer mosaic) the pixels are compressed in the original
    ENCODING's order. A format without ``;`` (old ROS 1 bags: ``"jpeg"``)
    means BGR. Returns the lower-case encoding name (``"bgr8"``,
    ``"rgb8"``, ``"bayer_rggb8"``, ...), or ``""`` for BGR by default."""
    original, sep, rest = fmt.lower().partition(";")
    if not sep:
        return ""
    _, compressed, target = rest.partition("compressed")
    target = target.strip() if compressed else ""
    return target or original.strip()


# --------------------------------------------------------------------------
# Time matching
# --------------------------------------------------------------------------


def interpolate_pose(
    stamps_ns: np.ndarray, poses: np.ndarray, t_ns: int, max_gap: float = 0.25, tolerance: float = 0.05
) -> Tuple[Optional[np.ndarray], str]:
    """The pose at time ``t_ns`` from odometry poses at sorted ``stamps_ns``.

    If odometry stamps ``a <= t <= b`` exist with ``b - a <= max_gap``
    seconds, the pose is interpolated linearly in time (x, y linearly, yaw
    along the shorter arc, result wrapped to (-π, π]); otherwise the nearest
    pose is used if it is at most ``tolerance`` seconds away; otherwise the
    result is ``None``. Returns ``(pose or None, reason)`` where ``reason``
    says how the pose was found or why there is none.
    """
    n = len(stamps_ns)
    if n == 0:
        return None, "no odometry"
    i = int(np.searchsorted(stamps_ns, t_ns, side="left"))
    if i < n and stamps_ns[i] == t_ns:
        return poses[i].copy(), "exact"
    if 0 < i < n:
        a, b = int(stamps_ns[i - 1]), int(stamps_ns[i])
        if (b - a) * 1e-9 <= max_gap:
            s = (t_ns - a) / (b - a)
            p0, p1 = poses[i - 1], poses[i]
            dyaw = math.remainder(float(p1[2] - p0[2]), 2 * math.pi)
            yaw = math.remainder(float(p0[2]) + s * dyaw, 2 * math.pi)
            if yaw == -math.pi:  # remainder's ties land on -π; the documented range is (-π, π]
                yaw = math.pi
            xy = p0[:2] + s * (p1[:2] - p0[:2])
            return np.array([xy[0], xy[1], yaw]), "interpolated"
    cand = [j for j in (i - 1, i) if 0 <= j < n]
    j = min(cand, key=lambda k: abs(int(stamps_ns[k]) - t_ns))
    dt = abs(int(stamps_ns[j]) - t_ns) * 1e-9
    if dt <= tolerance:
        return poses[j].copy(), "nearest"
    return None, (
        f"no odometry within {tolerance} s of the image stamp (nearest {dt:.3f} s away"
        + (f"; bracketing messages {(int(stamps_ns[i]) - int(stamps_ns[i - 1])) * 1e-9:.3f} s apart > max_gap "
           f"{max_gap} s" if 0 < i < n else "")
        + ")"
    )


# --------------------------------------------------------------------------
# The static transform tree
# --------------------------------------------------------------------------


def _compose_chain(edges: Dict[Tuple[str, str], np.ndarray], source: str, target: str) -> np.ndarray:
    """``T_source_target`` (target → source) through static transforms
    ``edges[(parent, child)] = T_parent_child``, walking the tree in either
    direction (breadth first)."""
    adj: Dict[str, List[Tuple[str, np.ndarray]]] = {}
    for (parent, child), T in edges.items():
        adj.setdefault(parent, []).append((child, T))
        adj.setdefault(child, []).append((parent, np.linalg.inv(T)))
    if source == target:
        return np.eye(4)
    known = sorted(adj)
    for name, what in ((source, "base frame"), (target, "camera frame")):
        if name not in adj:
            raise ValueError(f"{what} {name!r} is not in the static transforms; frames there: {known}")
    best: Dict[str, np.ndarray] = {source: np.eye(4)}
    queue = [source]
    while queue:
        f = queue.pop(0)
        for g, T in adj[f]:
            if g not in best:
                best[g] = best[f] @ T
                if g == target:
                    return best[g]
                queue.append(g)
    raise ValueError(f"no chain of static transforms from {source!r} to {target!r}; frames there: {known}")


# --------------------------------------------------------------------------
# The reader
# --------------------------------------------------------------------------


@dataclass
class BagFrame:
    """One camera frame from a bag.

    Attributes:
        index: the image message's position on its topic (0-based).
        stamp: the image's time stamp, seconds.
        image: H×W×3 uint8 RGB.
        pose: (3,) base pose ``(x, y, yaw)`` in the odometry frame at ``stamp``.
        camera: the camera (from CameraInfo, or the one given).
        T_world_camera: 4×4, camera → odometry frame:
            ``T_world_base(pose) · T_base_camera``.
        pose_match: how the pose was found ("exact", "interpolated", "nearest").
    """

    index: int
    stamp: float
    image: np.ndarray
    pose: np.ndarray
    camera: Any
    T_world_camera: np.ndarray
    pose_match: str


@dataclass
class SkippedFrame:
    """An image message that produced no frame, and why."""

    index: int
    stamp: float
    reason: str


def list_topics(path: PathLike) -> Dict[str, Tuple[str, int]]:
    """The topics of a bag: ``{topic: (message type, message count)}``.

    Raises:
        FileNotFoundError: no such file or directory (or a ROS 2 directory
            without ``metadata.yaml``).
        ValueError: a file rosbags cannot read (empty, truncated, corrupt,
            not a bag), naming it and keeping rosbags' reason.
    """
    _rosbags()
    with _open_bag(path) as reader:
        return {t: (str(info.msgtype), int(info.msgcount)) for t, info in reader.topics.items()}


#: Messages whose log times :func:`topic_rate` reads.
RATE_MESSAGES = 33


def topic_rate(path: PathLike, topic: str, messages: int = RATE_MESSAGES) -> Optional[float]:
    """The rate of ``topic`` in messages per second: one over the median
    interval between the log times of its first ``messages`` messages
    (their data is not deserialized). The median holds against a recorder's
    start-up burst and a few dropped messages. None when the topic has
    fewer than two messages there, or they share one log time.

    Raises:
        FileNotFoundError, ValueError: as :func:`list_topics`.
    """
    messages = max(2, int(messages))
    _rosbags()
    with _open_bag(path) as reader:
        times: List[int] = []
        connections = [c for c in reader.connections if c.topic == topic]
        if not connections:  # (none given, rosbags would read every topic)
            return None
        try:
            for _, t_log, _ in reader.messages(connections=connections):
                times.append(int(t_log))
                if len(times) >= messages:
                    break
        except Exception as e:  # only rosbags' code runs here: a damaged chunk
            raise _unreadable(_bag_paths(path)[0], e) from None
    times.sort()
    gaps = [b - a for a, b in zip(times, times[1:])]
    if not gaps:
        return None
    median = float(statistics.median(gaps))
    return 1e9 / median if median > 0 else None


@contextmanager
def _open_bag(path: PathLike) -> Iterator[Any]:
    """An open ``AnyReader`` of the bag; a bag rosbags cannot open is a
    ``ValueError`` naming it."""
    from rosbags.highlevel import AnyReader

    paths = _bag_paths(path)
    try:
        reader = AnyReader(paths, default_typestore=_default_typestore())
        reader.open()
    except FileNotFoundError:
        raise
    except Exception as e:  # AnyReaderError, UnicodeDecodeError, database errors … of a damaged file
        raise _unreadable(paths[0], e) from None
    try:
        yield reader
    finally:
        reader.close()


def _messages(reader: Any, path: Path, topics: Collection[str]) -> Iterator[Tuple[Any, int, Any]]:
    """``(connection, log time, message)`` of ``topics``, deserialized; a
    damaged message is a ``ValueError`` naming the bag."""
    connections = [c for c in reader.connections if c.topic in topics]
    if not connections:  # none given, rosbags would read every topic's messages
        return
    it = reader.messages(connections=connections)
    while True:
        try:
            conn, t_log, raw = next(it)
            msg = reader.deserialize(raw, conn.msgtype)
        except StopIteration:
            return
        except Exception as e:  # only rosbags' code runs here
            raise _unreadable(path, e) from None
        yield conn, t_log, msg


def _unreadable(path: Path, e: Exception) -> ValueError:
    return ValueError(f"{path}: not a ROS bag that rosbags can read ({type(e).__name__}: {one_line(e)})")


def _bag_paths(path: PathLike) -> List[Path]:
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"bag not found: {p}")
    return [p]


def _default_typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.LATEST)


def _describe_topics(topics: Dict[str, Tuple[str, int]]) -> str:
    return ", ".join(f"{t} ({m}, {c} msgs)" for t, (m, c) in sorted(topics.items())) or "none"


class BagSequence:
    """The camera frames of a ROS 1 or ROS 2 bag, with poses, cameras and
    ``T_world_camera`` (see the module docstring for the matching rules).

    Args:
        path: a ROS 1 ``.bag`` file or a ROS 2 bag directory (sqlite3 or mcap).
        image_topic: ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``.
        odometry_topic: ``nav_msgs/Odometry``.
        camera_info_topic: ``sensor_msgs/CameraInfo``; not needed when
            ``camera`` is given.
        camera: a :class:`travrs.Camera` to use instead of the bag's CameraInfo.
        T_base_camera: the 4×4 rigid extrinsic (camera optical frame → base);
            if None it is composed from ``tf_static_topic``.
        base_frame: the frame the chain starts from; default the odometry's
            ``child_frame_id``. It must be the frame whose origin is on the
            ground under the robot (REP 105 ``base_footprint``): if the
            odometry's child is an elevated ``base_link``, pass
            ``base_frame="base_footprint"``.
        camera_frame: where the chain ends; default the image's
            ``header.frame_id`` (an ``*_optical_frame``: x right, y down, z
            forward).
        max_gap, tolerance: the odometry matching rule, seconds.

    Raises (at construction):
        FileNotFoundError: no such bag.
        TypeError: ``camera`` is not a :class:`travrs.Camera`.
        ValueError: a file rosbags cannot read; a named topic is missing
            from the bag (the message lists the topics it has) or carries
            the wrong message type; there is no odometry; neither a
            CameraInfo topic nor a camera is given; no static transform
            chain and no ``T_base_camera``; a ``T_base_camera`` that is not
            a rigid 4×4 transform.
    """

    def __init__(
        self,
        path: PathLike,
        image_topic: str,
        odometry_topic: str,
        camera_info_topic: Optional[str] = None,
        *,
        camera: Any = None,
        T_base_camera: Optional[np.ndarray] = None,
        base_frame: Optional[str] = None,
        camera_frame: Optional[str] = None,
        tf_static_topic: str = "/tf_static",
        max_gap: float = 0.25,
        tolerance: float = 0.05,
    ):
        from . import _core

        _rosbags()
        self.path = Path(path)
        self.image_topic = image_topic
        self.odometry_topic = odometry_topic
        self.camera_info_topic = camera_info_topic
        self.max_gap = real("max_gap", max_gap, lo=0.0)
        self.tolerance = real("tolerance", tolerance, lo=0.0)
        if camera is not None and not isinstance(camera, _core.Camera):
            raise TypeError(f"camera: expected a travrs.Camera, got {camera!r}")
        if T_base_camera is not None:
            T_base_camera = _core.check_rigid_transform(T_base_camera, "T_base_camera")
        self.skipped: List[SkippedFrame] = []
        self._camera = camera
        self.topics = list_topics(self.path)
        self._check_topic("image_topic", image_topic, IMAGE_TYPES)
        self._check_topic("odometry_topic", odometry_topic, (ODOMETRY_TYPE,))
        if camera is None:
            if camera_info_topic is None:
                raise ValueError(
                    "camera: no camera given and no camera_info_topic; pass camera=travrs.Camera(...) or name the "
                    f"CameraInfo topic (topics in the bag: {_describe_topics(self.topics)})"
                )
            self._check_topic("camera_info_topic", camera_info_topic, (CAMERA_INFO_TYPE,))
        self._load_small_messages(tf_static_topic)
        if T_base_camera is not None:
            self.T_base_camera = T_base_camera
        else:
            self.T_base_camera = self._extrinsic(tf_static_topic, base_frame, camera_frame)

    # -- set-up -------------------------------------------------------------

    def _check_topic(self, arg: str, topic: str, types: Sequence[str]) -> None:
        if topic not in self.topics:
            raise ValueError(
                f"{arg}: topic {topic!r} is not in {self.path}; topics in the bag: {_describe_topics(self.topics)}"
            )
        msgtype = self.topics[topic][0]
        if msgtype not in types:
            raise ValueError(f"{arg}: topic {topic!r} carries {msgtype}, expected {' or '.join(types)}")

    def _load_small_messages(self, tf_static_topic: str) -> None:
        """Reads odometry, camera info and static transforms (one pass that
        does not touch the images)."""
        odo_t: List[int] = []
        odo_p: List[np.ndarray] = []
        self.odometry_frames: Tuple[str, str] = ("", "")
        self.bad_odometry = 0
        infos: List[Tuple[int, Any]] = []
        self._tf_edges: Dict[Tuple[str, str], np.ndarray] = {}
        wanted = {self.odometry_topic, tf_static_topic}
        if self._camera is None and self.camera_info_topic:
            wanted.add(self.camera_info_topic)
        with _open_bag(self.path) as reader:
            for conn, t_log, msg in _messages(reader, self.path, wanted):
                if conn.topic == self.odometry_topic:
                    p = _planar_pose(msg.pose.pose) if _finite_pose(msg.pose.pose) else None
                    if p is None or not np.all(np.isfinite(p)):
                        self.bad_odometry += 1
                        continue
                    odo_t.append(_stamp_ns(msg) or t_log)
                    odo_p.append(p)
                    self.odometry_frames = (_strip(msg.header.frame_id), _strip(msg.child_frame_id))
                elif conn.topic == tf_static_topic and conn.msgtype == TF_TYPE:
                    for tr in msg.transforms:
                        key = (_strip(tr.header.frame_id), _strip(tr.child_frame_id))
                        self._tf_edges[key] = transform_matrix(tr.transform)
                elif conn.topic == self.camera_info_topic:
                    infos.append((_stamp_ns(msg) or t_log, msg))
        if not odo_t:
            raise ValueError(
                f"odometry_topic: {self.odometry_topic!r} has no usable message"
                + (f" ({self.bad_odometry} with NaN/infinite poses)" if self.bad_odometry else "")
            )
        order = np.argsort(np.asarray(odo_t, np.int64), kind="stable")
        self.odometry_stamps = np.asarray(odo_t, np.int64)[order]
        self.odometry_poses = np.asarray(odo_p, np.float64)[order]
        infos.sort(key=lambda x: x[0])
        self._info_stamps = np.asarray([t for t, _ in infos], np.int64)
        self._infos = [m for _, m in infos]
        if self._camera is None and not self._infos:
            raise ValueError(
                f"camera_info_topic: {self.camera_info_topic!r} has no message; pass camera=travrs.Camera(...)"
            )
        self._cameras: Dict[Tuple[Any, ...], Any] = {}

    def _extrinsic(self, tf_topic: str, base_frame: Optional[str], camera_frame: Optional[str]) -> np.ndarray:
        if not self._tf_edges:
            raise ValueError(
                f"T_base_camera: not given and the bag has no static transforms on {tf_topic!r}; "
                "pass T_base_camera= (the camera optical frame → base, 4×4)"
            )
        base = _strip(base_frame) if base_frame else self.odometry_frames[1]
        if not base:
            raise ValueError("base_frame: the odometry has no child_frame_id; pass base_frame=")
        cam = _strip(camera_frame) if camera_frame else self._first_image_frame()
        if not cam:
            raise ValueError("camera_frame: the images have no header.frame_id; pass camera_frame=")
        self.base_frame, self.camera_frame = base, cam
        return _compose_chain(self._tf_edges, base, cam)

    def _first_image_frame(self) -> str:
        with _open_bag(self.path) as reader:
            for _, _, msg in _messages(reader, self.path, [self.image_topic]):
                return _strip(msg.header.frame_id)
        return ""

    # -- frames -------------------------------------------------------------

    def _camera_at(self, t_ns: int) -> Any:
        if self._camera is not None:
            return self._camera
        i = int(np.searchsorted(self._info_stamps, t_ns))
        cand = [j for j in (i - 1, i) if 0 <= j < len(self._infos)]
        j = min(cand, key=lambda k: abs(int(self._info_stamps[k]) - t_ns))
        msg = self._infos[j]
        key = _info_key(msg)
        if key not in self._cameras:
            from . import Camera  # type: ignore[attr-defined]  # travrs.Camera (footprint module)

            self._cameras[key] = Camera.from_camera_info(msg)
        return self._cameras[key]

    def __iter__(self) -> Iterator[BagFrame]:
        """Yields the frames in the bag's order (receive time); frames without
        a pose are skipped and recorded in :attr:`skipped` (reset at each
        iteration)."""
        from .trajectory import world_from_base

        self.skipped = []
        with _open_bag(self.path) as reader:
            for index, (_, t_log, msg) in enumerate(_messages(reader, self.path, [self.image_topic])):
                t_ns = _stamp_ns(msg) or t_log
                pose, how = interpolate_pose(self.odometry_stamps, self.odometry_poses, t_ns, self.max_gap,
                                             self.tolerance)
                if pose is None:
                    self.skipped.append(SkippedFrame(index, t_ns * 1e-9, how))
                    continue
                image = decode_image(msg)
                camera = self._camera_at(t_ns)
                w, h = getattr(camera, "width", None), getattr(camera, "height", None)
                if w is not None and h is not None and (int(w), int(h)) != (image.shape[1], image.shape[0]):
                    raise ValueError(
                        f"camera: calibrated for {w}×{h} but {self.image_topic!r} has {image.shape[1]}×"
                        f"{image.shape[0]} images; pass camera=<camera>.rescaled({image.shape[1]}, {image.shape[0]})"
                    )
                T = world_from_base(pose) @ self.T_base_camera
                yield BagFrame(index, t_ns * 1e-9, image, pose, camera, T, how)

    def frames(self) -> List[BagFrame]:
        """All frames as a list."""
        return list(self)


def _finite_pose(pose: Any) -> bool:
    p, q = pose.position, pose.orientation
    v = np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], np.float64)
    return bool(np.all(np.isfinite(v)) and np.linalg.norm(v[3:]) > 1e-9)


def _info_key(msg: Any) -> Tuple[Any, ...]:
    def field(*names: str) -> Tuple[float, ...]:
        for n in names:
            if hasattr(msg, n):
                return tuple(float(v) for v in np.asarray(getattr(msg, n)).ravel())
        return ()

    roi = getattr(msg, "roi", None)
    window = tuple(int(getattr(roi, n, 0)) for n in ("x_offset", "y_offset", "width", "height")) if roi else ()
    return (int(msg.width), int(msg.height), str(msg.distortion_model), field("k", "K"), field("d", "D"), window,
            int(getattr(msg, "binning_x", 0)), int(getattr(msg, "binning_y", 0)))


def read_frames(path: PathLike, image_topic: str, odometry_topic: str, camera_info_topic: Optional[str] = None,
                **kwargs: Any) -> Iterator[BagFrame]:
    """Iterates the frames of a bag: ``iter(BagSequence(...))``."""
    return iter(BagSequence(path, image_topic, odometry_topic, camera_info_topic, **kwargs))
