"""Cameras: the lens models of the Rust core, and reading calibrations.

``travrs.Camera`` is the compiled camera (``travrs._core.Camera``: projection,
unprojection, valid field of view, resizing) plus constructors for the
calibration formats a robot meets:

* :meth:`Camera.from_opencv_yaml` — an OpenCV ``FileStorage`` file (the
  output of OpenCV's calibration samples, ``camera_matrix`` as
  ``!!opencv-matrix``) or a ROS ``camera_calibration`` YAML (``camera_matrix:
  {rows, cols, data}``);
* :meth:`Camera.from_camera_info` — a ROS ``sensor_msgs/CameraInfo`` message
  or dict, ROS 1 (``K``, ``D``) or ROS 2 (``k``, ``d``) field names.

Conventions: optical frame x right, y down, z forward; pixel ``(u, v)`` =
(column, row) with centres at integer coordinates (OpenCV and ROS).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core

PathLike = Union[str, "os.PathLike[str]"]

#: ROS ``distortion_model`` names and the lens model each maps to.
ROS_DISTORTION_MODELS: Dict[str, str] = {
    "plumb_bob": "pinhole",
    "rational_polynomial": "pinhole",
    "equidistant": "fisheye",
    "fisheye": "fisheye",
}


class Camera(_core.Camera):
    """A calibrated camera: pinhole with OpenCV distortion (plumb bob
    ``k1 k2 p1 p2 [k3]`` or rational ``k1..k6``, as ``cv2.projectPoints``) or the
    equidistant fisheye ``k1..k4`` of ``cv2.fisheye``.

    ``Camera(K, width, height, distortion=None, model="pinhole")``; see
    ``travrs._core.Camera`` for the models, the valid field of view and the
    errors. Methods: ``project(points_camera)``, ``unproject(pixels)``,
    ``rescaled(width, height)``; attributes ``K``, ``width``, ``height``,
    ``distortion``, ``model``, ``max_angle``. Instances pickle.
    """

    @classmethod
    def from_opencv_yaml(cls, path: PathLike) -> "Camera":
        """Reads a camera from an OpenCV FileStorage YAML/XML file or a ROS
        ``camera_calibration`` YAML.

        Fields: ``image_width``, ``image_height``, ``camera_matrix`` (an
        ``!!opencv-matrix`` or a ``{rows, cols, data}`` map) and
        ``distortion_coefficients`` are required; the lens model comes from
        ``distortion_model`` (ROS names: ``plumb_bob``, ``rational_polynomial``,
        ``equidistant``; also ``pinhole``/``fisheye``) or OpenCV's
        ``fisheye_model: 1``, and defaults to the pinhole model.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a file OpenCV can parse, a missing or malformed
                field (named), an unsupported distortion model.
        """
        import cv2

        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"camera calibration file not found: {p}")
        try:
            fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as e:  # OpenCV's parser raises either
            reason = str(e.__cause__ or e).strip().splitlines()[-1]
            raise ValueError(f"{p}: not a YAML/XML file OpenCV can read ({reason})") from None
        if not fs.isOpened():
            raise ValueError(f"{p}: not a YAML/XML file OpenCV can read")
        try:
            where = str(p)
            width = _fs_int(fs, where, "image_width")
            height = _fs_int(fs, where, "image_height")
            K = _fs_matrix(fs, where, "camera_matrix", 9)
            D = _fs_matrix(fs, where, "distortion_coefficients", None)
            model = _fs_model(fs, where)
        finally:
            fs.release()
        model, D = _lens_from_name(model, D, where)
        try:
            return cls(np.asarray(K, dtype=float).reshape(3, 3), width, height, D, model)
        except (ValueError, TypeError) as e:
            raise type(e)(f"{where}: {e}") from None

    @classmethod
    def from_camera_info(cls, msg: Any) -> "Camera":
        """A camera from a ROS ``sensor_msgs/CameraInfo`` (message object, as
        from ``rosbags`` or ``rclpy``/``rospy``, or a dict).

        Reads ``width``, ``height``, ``K``/``k`` (9 values), ``D``/``d`` and
        ``distortion_model`` (``plumb_bob``, ``rational_polynomial``,
        ``equidistant``; an empty model with empty ``D`` means no distortion).
        ``K`` and ``D`` describe the raw (unrectified) image. When the message
        has a region of interest (``roi`` with non-zero size) and/or binning
        (``binning_x``/``binning_y`` > 1), the camera describes the image as
        published: the ROI shifts the principal point, binning ``b`` maps pixel
        centres, ``c' = (c + 0.5)/b − 0.5``, ``f' = f/b``, side ``⌊side/b⌋``.

        Raises:
            ValueError: a missing field (named, with both ROS spellings), a
                zero image size (uncalibrated camera), an unsupported
                ``distortion_model``, or invalid intrinsics.
        """
        width = _info_int(msg, ("width",))
        height = _info_int(msg, ("height",))
        if width <= 0 or height <= 0:
            raise ValueError(
                f"camera_info: width and height must be positive, got {width}×{height} (an uncalibrated camera?)"
            )
        K = np.asarray(_info_seq(msg, ("k", "K")), dtype=float)
        if K.size != 9:
            raise ValueError(f"camera_info: field k/K: expected 9 values, got {K.size}")
        K = K.reshape(3, 3).copy()
        D = list(_info_seq(msg, ("d", "D")))
        name = _info_field(msg, ("distortion_model",))
        model, D = _lens_from_name(str(name), D, "camera_info")

        roi = _info_field(msg, ("roi",), required=False)
        if roi is not None:
            rw, rh = int(_info_field(roi, ("width",), required=False) or 0), int(_info_field(roi, ("height",), required=False) or 0)
            if rw > 0 and rh > 0 and (rw, rh) != (width, height):
                K[0, 2] -= float(_info_field(roi, ("x_offset",), required=False) or 0)
                K[1, 2] -= float(_info_field(roi, ("y_offset",), required=False) or 0)
                width, height = rw, rh
        bx = int(_info_field(msg, ("binning_x",), required=False) or 1) or 1
        by = int(_info_field(msg, ("binning_y",), required=False) or 1) or 1
        if bx < 0 or by < 0:
            raise ValueError(f"camera_info: binning must be ≥ 0, got binning_x={bx}, binning_y={by}")
        if bx > 1 or by > 1:
            K[0, 0] /= bx
            K[0, 1] /= bx
            K[0, 2] = (K[0, 2] + 0.5) / bx - 0.5
            K[1, 1] /= by
            K[1, 2] = (K[1, 2] + 0.5) / by - 0.5
            width, height = width // bx, height // by
        try:
            return cls(K, width, height, D, model)
        except (ValueError, TypeError) as e:
            raise type(e)(f"camera_info: {e}") from None


# ---------------------------------------------------------------- helpers


def _lens_from_name(name: str, D: Sequence[float], where: str) -> Tuple[str, Optional[List[float]]]:
    """Maps a distortion-model name to ``(model, coefficients)``."""
    d = [float(v) for v in D]
    key = name.strip().lower()
    if key in ("", "none"):
        if any(v != 0.0 for v in d):
            raise ValueError(f"{where}: distortion coefficients {d} given without a distortion_model")
        return "pinhole", None
    if key == "pinhole":
        return "pinhole", d or None
    if key not in ROS_DISTORTION_MODELS:
        raise ValueError(
            f"{where}: distortion_model {name!r} is not supported; expected one of "
            f"{', '.join(sorted(ROS_DISTORTION_MODELS))} (pinhole with OpenCV distortion, or equidistant fisheye)"
        )
    model = ROS_DISTORTION_MODELS[key]
    if key == "rational_polynomial" and len(d) != 8:
        raise ValueError(f"{where}: distortion_model 'rational_polynomial' takes 8 coefficients, got {len(d)}")
    if key == "plumb_bob" and len(d) not in (4, 5):
        raise ValueError(f"{where}: distortion_model 'plumb_bob' takes 4 or 5 coefficients, got {len(d)}")
    if model == "fisheye" and len(d) != 4:
        raise ValueError(f"{where}: distortion_model {name!r} takes 4 coefficients (k1..k4), got {len(d)}")
    return model, d


def _fs_node(fs: Any, where: str, key: str) -> Any:
    node = fs.getNode(key)
    if node is None or node.empty() or node.isNone():
        raise ValueError(f"{where}: missing field {key!r}")
    return node


def _fs_int(fs: Any, where: str, key: str) -> int:
    node = _fs_node(fs, where, key)
    if not (node.isInt() or node.isReal()):
        raise ValueError(f"{where}: field {key!r} must be a number")
    v = node.real()
    if v != int(v):
        raise ValueError(f"{where}: field {key!r} must be an integer, got {v}")
    return int(v)


def _fs_matrix(fs: Any, where: str, key: str, size: Optional[int]) -> List[float]:
    node = _fs_node(fs, where, key)
    if node.isMap():
        data = node.getNode("data")
        if data.empty() or data.isNone():
            m = node.mat()  # an !!opencv-matrix without a readable data list
            if m is None:
                raise ValueError(f"{where}: field {key!r} has no 'data'")
            values = [float(v) for v in np.asarray(m).ravel()]
        elif data.isSeq():
            values = [data.at(i).real() for i in range(data.size())]
        else:
            raise ValueError(f"{where}: field {key!r}: 'data' must be a list of numbers")
    elif node.isSeq():
        values = [node.at(i).real() for i in range(node.size())]
    else:
        raise ValueError(f"{where}: field {key!r} must be a matrix or a list of numbers")
    if size is not None and len(values) != size:
        raise ValueError(f"{where}: field {key!r}: expected {size} values, got {len(values)}")
    return values


def _fs_model(fs: Any, where: str) -> str:
    node = fs.getNode("distortion_model")
    if node is not None and not node.empty() and not node.isNone():
        if not node.isString():
            raise ValueError(f"{where}: field 'distortion_model' must be a string")
        return node.string()
    flag = fs.getNode("fisheye_model")
    if flag is not None and not flag.empty() and not flag.isNone() and flag.real() != 0:
        return "fisheye"
    return "pinhole"


def _info_field(msg: Any, names: Sequence[str], required: bool = True) -> Any:
    for n in names:
        if isinstance(msg, dict):
            if n in msg:
                return msg[n]
        elif hasattr(msg, n):
            return getattr(msg, n)
    if required:
        spelled = " / ".join(repr(n) for n in names)
        raise ValueError(f"camera_info: missing field {spelled}")
    return None


def _info_int(msg: Any, names: Sequence[str]) -> int:
    v = _info_field(msg, names)
    try:
        return int(v)
    except (TypeError, ValueError):
        raise ValueError(f"camera_info: field {names[0]!r} must be an integer, got {v!r}") from None


def _info_seq(msg: Any, names: Sequence[str]) -> List[float]:
    v = _info_field(msg, names)
    try:
        return [float(x) for x in np.asarray(v, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise ValueError(f"camera_info: field {'/'.join(names)} must be a list of numbers, got {v!r}") from None
