"""Cameras: the lens models of the Rust core, and reading calibrations.

``travrs.Camera`` is the compiled camera (``travrs._core.Camera``: projection,
unprojection, valid field of view, resizing) plus constructors for the
calibration formats a robot meets:

* :meth:`Camera.from_opencv_yaml` — an OpenCV ``FileStorage`` file (the
  output of OpenCV's calibration samples, ``camera_matrix`` as
  ``!!opencv-matrix``) or a ROS ``camera_calibration`` YAML (``camera_matrix:
  {rows, cols, data}``);
* :meth:`Camera.from_kalibr_yaml` — one camera of a Kalibr camera chain
  (``camchain.yaml``: ``intrinsics``, ``radtan``/``equidistant``);
* :meth:`Camera.from_camera_info` — a ROS ``sensor_msgs/CameraInfo`` message
  or dict, ROS 1 (``K``, ``D``) or ROS 2 (``k``, ``d``) field names.

Conventions: optical frame x right, y down, z forward; pixel ``(u, v)`` =
(column, row) with centres at integer coordinates (OpenCV and ROS).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._args import integer
from ._messages import one_line

PathLike = Union[str, "os.PathLike[str]"]

#: ROS ``distortion_model`` names and the lens model each maps to.
ROS_DISTORTION_MODELS: Dict[str, str] = {
    "plumb_bob": "pinhole",
    "rational_polynomial": "pinhole",
    "equidistant": "fisheye",
    "fisheye": "fisheye",
}

#: The largest side ``travrs._core.Camera`` accepts.
_MAX_SIDE = 65536
#: ROS ``CameraInfo`` sizes, offsets and binning are ``uint32``.
_UINT32 = 2**32 - 1
#: The most distortion coefficients OpenCV's models have (k1..k6, p1, p2, s1..s4, τx, τy).
_MAX_DISTORTION = 14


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
        ``fisheye_model: 1``, and defaults to the pinhole model. Sizes must
        be integers, matrix entries numbers. The same files read the same
        with OpenCV 4 and 5 (OpenCV 4 needs a ``%YAML`` first line, which ROS
        files lack, reads ``true`` as a string and integers in 32 bits; each
        is made up for).

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a file OpenCV can parse, a missing or malformed
                field (named: a size that is not an integer, a matrix entry
                that is not a number, too many values), an unsupported
                distortion model.
        """
        import cv2

        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"camera calibration file not found: {p}")
        try:
            fs = _open_filestorage(cv2, p)
        except (cv2.error, SystemError) as e:  # OpenCV's parser raises either
            reason = str(e.__cause__ or e).strip().splitlines()[-1]
            raise ValueError(f"{p}: not a YAML/XML file OpenCV can read ({reason})") from None
        if not fs.isOpened():
            raise ValueError(f"{p}: not a YAML/XML file OpenCV can read")
        try:
            where = str(p)
            width = _fs_int(fs, p, "image_width")
            height = _fs_int(fs, p, "image_height")
            K = _fs_matrix(fs, where, "camera_matrix", 9, 9)
            D = _fs_matrix(fs, where, "distortion_coefficients", 0, _MAX_DISTORTION)
            model = _fs_model(fs, where)
        finally:
            fs.release()
        model, D = _lens_from_name(model, D, where)
        try:
            return cls(np.asarray(K, dtype=float).reshape(3, 3), width, height, D, model)
        except (ValueError, TypeError) as e:
            raise type(e)(f"{where}: {e}") from None

    @classmethod
    def from_kalibr_yaml(cls, path: PathLike, camera: Optional[str] = None) -> "Camera":
        """Reads one camera of a Kalibr camera chain (``camchain.yaml`` or
        ``camchain-imucam.yaml``, as ``kalibr_calibrate_cameras`` writes it).

        Kalibr names each camera ``cam0``, ``cam1``, ... with
        ``camera_model`` (only ``pinhole`` is supported), ``intrinsics``
        ``[fu, fv, pu, pv]``, ``distortion_model`` (``radtan``: OpenCV's plumb
        bob ``k1 k2 p1 p2``; ``equidistant``: the fisheye ``k1..k4``;
        ``none``), ``distortion_coeffs`` and ``resolution`` ``[width,
        height]``. The extrinsics (``T_cam_imu``, ``T_cn_cnm1``) are not read.
        The file is parsed by PyYAML (OpenCV's parser refuses the block style
        Kalibr's files are written in).

        Args:
            path: the YAML file.
            camera: which camera (``"cam1"``); may be left out when the file
                holds one.

        Raises:
            FileNotFoundError: no such file.
            TypeError: ``camera`` is not a string.
            ValueError: not YAML, no such camera (the ones there are named),
                several cameras and no ``camera``, a missing or malformed
                field (named), an unsupported camera or distortion model.
        """
        import yaml

        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"camera calibration file not found: {p}")
        if camera is not None and not isinstance(camera, str):
            raise TypeError(f"camera: expected a camera name such as 'cam0', got {camera!r}")
        try:
            doc = yaml.safe_load(p.read_text(encoding="utf-8"))
        except (yaml.YAMLError, UnicodeDecodeError) as e:
            raise ValueError(f"{p}: not a YAML file ({one_line(e)})") from None
        names = sorted((n for n in doc if isinstance(n, str) and re.fullmatch(r"cam[0-9]+", n)),
                       key=lambda n: int(n[3:])) if isinstance(doc, dict) else []
        if not names:
            raise ValueError(f"{p}: no camera (cam0, cam1, ...) in this file; is it a Kalibr camera chain?")
        if camera is None:
            if len(names) > 1:
                raise ValueError(f"{p}: holds cameras {', '.join(names)}: say which one (camera=...)")
            camera = names[0]
        if camera not in names:
            raise ValueError(f"{p}: no camera {camera!r}; the file holds {', '.join(names)}")
        cam, where = doc[camera], f"{p}: {camera}"
        if not isinstance(cam, dict):
            raise ValueError(f"{where}: expected a map of the camera's fields, got {cam!r}")

        def field(key: str) -> Any:
            if key not in cam:
                raise ValueError(f"{where}: missing field {key!r}")
            return cam[key]

        def numbers(key: str, n: Optional[int] = None) -> List[float]:
            v = field(key)
            ok = isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
            if not ok or (n is not None and len(v) != n):
                want = f"a list of {n} numbers" if n is not None else "a list of numbers"
                raise ValueError(f"{where}: field {key!r}: expected {want}, got {v!r}")
            return [float(x) for x in v]

        if field("camera_model") != "pinhole":
            raise ValueError(f"{where}: field 'camera_model': only 'pinhole' is supported, got {cam['camera_model']!r}")
        fu, fv, pu, pv = numbers("intrinsics", 4)
        size = field("resolution")
        if not (isinstance(size, list) and len(size) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) for v in size)):
            raise ValueError(f"{where}: field 'resolution': expected [width, height] in integers, got {size!r}")
        width, height = (integer(f"{where}: field 'resolution'", v, 1, _MAX_SIDE) for v in size)
        lenses = {"radtan": ("pinhole", 4), "equidistant": ("fisheye", 4), "none": ("pinhole", 0)}
        name = field("distortion_model")
        if not isinstance(name, str) or name not in lenses:
            raise ValueError(f"{where}: field 'distortion_model': expected one of {', '.join(lenses)}, got {name!r}")
        lens, n = lenses[name]
        if n:
            D = numbers("distortion_coeffs", n)
        elif "distortion_coeffs" in cam and any(numbers("distortion_coeffs")):
            raise ValueError(f"{where}: field 'distortion_coeffs': 'none' takes no coefficients, got {cam['distortion_coeffs']!r}")
        else:
            D = []
        K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
        try:
            return cls(K, width, height, D if n else None, lens)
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
        The ROI is in the calibrated (unbinned) image and must lie inside it.

        Raises:
            TypeError: a size, offset or binning that is not an integer.
            ValueError: a missing field (named, with both ROS spellings), a
                zero image size (uncalibrated camera), a value outside
                ``uint32``, a ROI outside the image, an unsupported
                ``distortion_model``, or invalid intrinsics.
        """
        width = _info_int(msg, "width")
        height = _info_int(msg, "height")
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
        if roi is not None and (isinstance(roi, (str, bytes, int, float, list, tuple)) or
                                not (isinstance(roi, dict) or hasattr(roi, "width"))):
            # A RegionOfInterest is a message or a dict; anything else would be read as "no ROI".
            raise TypeError(f"camera_info: field 'roi': expected a RegionOfInterest (or a dict), got {roi!r}")
        if roi is not None:
            x, y, rw, rh = (_info_int(roi, n, 0, "roi.") for n in ("x_offset", "y_offset", "width", "height"))
            if rw > 0 and rh > 0:
                if x + rw > width or y + rh > height:
                    raise ValueError(
                        f"camera_info: roi {rw}×{rh} at ({x}, {y}) does not lie inside the {width}×{height} image"
                    )
                K[0, 2] -= x
                K[1, 2] -= y
                width, height = rw, rh
        bx = _info_int(msg, "binning_x", 0) or 1
        by = _info_int(msg, "binning_y", 0) or 1
        if width < bx or height < by:
            raise ValueError(f"camera_info: binning {bx}×{by} is larger than the {width}×{height} image")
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


def _open_filestorage(cv2: Any, p: Path) -> Any:
    """``cv2.FileStorage`` of ``p`` for reading. OpenCV 4.x reads YAML only
    after a ``%YAML`` directive, which ROS ``camera_calibration`` files do not
    have (OpenCV 5 does not need it): when the file fails to open and starts
    with none of the signatures OpenCV knows, its text is read again with
    ``%YAML:1.0`` in front."""
    try:
        return cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError):
        text = p.read_text(encoding="utf-8", errors="replace")
        if text.lstrip("\ufeff \t\r\n").startswith(("%YAML", "<", "{")):
            raise
    return cv2.FileStorage("%YAML:1.0\n" + text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY)


def _fs_node(fs: Any, where: str, key: str) -> Any:
    node = fs.getNode(key)
    if node is None or node.empty() or node.isNone():
        raise ValueError(f"{where}: missing field {key!r}")
    return node


def _fs_describe(node: Any) -> str:
    """What a FileNode holds, for error messages (``real()`` of a string or
    a map is DBL_MAX, not an error)."""
    if node.isInt() or node.isReal():
        return repr(node.real())
    if node.isString():
        return repr(node.string())
    return "a map" if node.isMap() else "a list" if node.isSeq() else "an empty value"


def _fs_int(fs: Any, path: Path, key: str) -> int:
    node = _fs_node(fs, str(path), key)
    # OpenCV 5 reads YAML `true`/`false` as the integers 1/0, OpenCV 4 as the strings.
    boolean = ((node.isInt() and node.real() in (0, 1)) or (node.isString() and node.string() in ("true", "false"))) \
        and _yaml_bool(path, key)
    if not node.isInt() or boolean:
        what = "a boolean" if boolean else _fs_describe(node)
        raise ValueError(f"{path}: field {key!r}: expected an integer, got {what}")
    value = int(node.real())
    # OpenCV 4 keeps integers in 32 bits (4294967936 reads as 640): the literal, when it is the one read.
    m = re.search(rf"^\s*{re.escape(key)}\s*:\s*([+-]?[0-9]+)\s*(#.*)?$", _yaml_text(path), re.MULTILINE)
    if m is not None and (int(m.group(1)) + 2**31) % 2**32 - 2**31 == value:
        value = int(m.group(1))
    return integer(f"{path}: field {key!r}", value, 1, _MAX_SIDE)


def _yaml_text(path: Path) -> str:
    return path.read_text(encoding="utf-8", errors="replace")


def _yaml_bool(path: Path, key: str) -> bool:
    text = _yaml_text(path)
    return re.search(rf"^\s*{re.escape(key)}\s*:\s*(true|false)\s*(#.*)?$", text, re.MULTILINE) is not None


def _fs_matrix(fs: Any, where: str, key: str, min_size: int, max_size: int) -> List[float]:
    """The numbers of a matrix field: an ``!!opencv-matrix`` or ``{rows,
    cols, data}`` map, or a plain list, of ``min_size`` to ``max_size``
    values (the size is checked before reading: ``at(i)`` walks the list)."""
    node = _fs_node(fs, where, key)
    shape = None
    if node.isMap():
        rows, cols = node.getNode("rows"), node.getNode("cols")
        if rows.isInt() and cols.isInt():
            shape = (int(rows.real()), int(cols.real()))
        node = node.getNode("data")
        if node is None or node.empty() or node.isNone():
            raise ValueError(f"{where}: field {key!r} has no 'data'")
        if not node.isSeq():
            raise ValueError(f"{where}: field {key!r}: 'data' must be a list of numbers, got {_fs_describe(node)}")
    elif not node.isSeq():
        raise ValueError(f"{where}: field {key!r} must be a matrix or a list of numbers, got {_fs_describe(node)}")
    n = node.size()
    if not min_size <= n <= max_size:
        want = f"{max_size}" if min_size == max_size else f"at most {max_size}"
        raise ValueError(f"{where}: field {key!r}: expected {want} values, got {n}")
    if shape is not None and shape[0] * shape[1] != n:
        raise ValueError(f"{where}: field {key!r}: {n} values in 'data' for rows: {shape[0]}, cols: {shape[1]}")
    values = []
    for i in range(n):
        v = node.at(i)
        if not (v.isInt() or v.isReal()):
            raise ValueError(f"{where}: field {key!r}: expected numbers, got {_fs_describe(v)} at index {i}")
        values.append(v.real())
    return values


def _fs_model(fs: Any, where: str) -> str:
    node = fs.getNode("distortion_model")
    if node is not None and not node.empty() and not node.isNone():
        if not node.isString():
            raise ValueError(f"{where}: field 'distortion_model' must be a string")
        return node.string()
    flag = fs.getNode("fisheye_model")
    if flag is not None and not flag.empty() and not flag.isNone():
        if not flag.isInt() or flag.real() not in (0, 1):
            raise ValueError(f"{where}: field 'fisheye_model': expected 0 or 1, got {_fs_describe(flag)}")
        if flag.real() == 1:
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


def _info_int(msg: Any, name: str, default: Optional[int] = None, prefix: str = "") -> int:
    """An integer field (``uint32`` in ROS); ``default`` where it is
    missing or None, if given."""
    v = _info_field(msg, (name,), required=default is None)
    if v is None and default is not None:
        return default
    return integer(f"camera_info: field {prefix + name!r}", v, 0, _UINT32)


def _info_seq(msg: Any, names: Sequence[str]) -> List[float]:
    v = _info_field(msg, names)
    try:
        return [float(x) for x in np.asarray(v, dtype=float).ravel()]
    except (TypeError, ValueError):
        raise ValueError(f"camera_info: field {'/'.join(names)} must be a list of numbers, got {v!r}") from None
