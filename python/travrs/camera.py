"""Cameras: the lens models of the Rust core, and reading calibrations.

``travrs.Camera`` is the compiled camera (``travrs._core.Camera``: projection,
unprojection, valid field of view, resizing) plus constructors for the
calibration formats a robot meets:

* :meth:`Camera.from_opencv_yaml` — an OpenCV ``FileStorage`` file (the
  output of OpenCV's calibration samples, ``camera_matrix`` as
  ``!!opencv-matrix``; YAML, JSON or XML) or a ROS ``camera_calibration`` YAML
  (``camera_matrix: {rows, cols, data}``);
* :meth:`Camera.from_kalibr_yaml` — one camera of a Kalibr camera chain
  (``camchain.yaml``: ``intrinsics``, ``radtan``/``equidistant``);
* :meth:`Camera.from_file` — either of the two above, told apart by content;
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
import yaml

from . import _core
from ._args import integer
from ._messages import one_line

__all__ = ["Camera", "ROS_DISTORTION_MODELS"]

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
        be integers, matrix entries numbers. YAML (and JSON) is parsed by
        PyYAML, with OpenCV's ``%YAML:1.0`` line and ``!!opencv-matrix`` tags
        understood and YAML 1.2 floats (``1e-3``) read as numbers, so a file
        reads the same whatever the OpenCV version; XML by
        ``cv2.FileStorage``.

        Raises:
            FileNotFoundError: no such file.
            ValueError: not a file that parses, a missing or malformed
                field (named: a size that is not an integer, a matrix entry
                that is not a number, too many values), an unsupported
                distortion model.
        """
        p = Path(path)
        return cls._from_opencv_doc(_read_calibration_file(p), str(p))

    @classmethod
    def _from_opencv_doc(cls, doc: Any, where: str) -> "Camera":
        width = _calib_int(doc, where, "image_width")
        height = _calib_int(doc, where, "image_height")
        K = _calib_numbers(doc, where, "camera_matrix", 9, 9)
        D = _calib_numbers(doc, where, "distortion_coefficients", 0, _MAX_DISTORTION)
        model = _calib_model(doc, where)
        model, dist = _lens_from_name(model, D, where)
        try:
            return cls(np.asarray(K, dtype=float).reshape(3, 3), width, height, dist, model)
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
        Kalibr's files are written in), as ``from_opencv_yaml`` parses YAML.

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
        p = Path(path)
        _check_camera_name(camera)
        return cls._from_kalibr_doc(_read_calibration_file(p, xml=False), p, camera)

    @classmethod
    def from_file(cls, path: PathLike, camera: Optional[str] = None) -> "Camera":
        """Reads a camera from a calibration file in any format travrs
        knows: a Kalibr camera chain (top-level ``cam0``, ``cam1``, ...;
        ``camera`` names one, see :meth:`from_kalibr_yaml`), else an OpenCV
        or ROS calibration (:meth:`from_opencv_yaml`; ``camera`` must then be
        None).

        Raises:
            FileNotFoundError, TypeError, ValueError: as the two readers.
        """
        p = Path(path)
        _check_camera_name(camera)
        doc = _read_calibration_file(p)
        if _kalibr_cameras(doc):
            return cls._from_kalibr_doc(doc, p, camera)
        if camera is not None:
            raise ValueError(f"{p}: camera {camera!r} given, but this is not a Kalibr camera chain (no cam0, cam1, ...)")
        return cls._from_opencv_doc(doc, str(p))

    @classmethod
    def _from_kalibr_doc(cls, doc: Any, p: Path, camera: Optional[str]) -> "Camera":
        names = _kalibr_cameras(doc)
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
            raise ValueError(f"{where}: expected a map of the camera's fields, got {_describe(cam)}")
        model = _calib_field(cam, where, "camera_model")
        if model != "pinhole":
            raise ValueError(f"{where}: field 'camera_model': only 'pinhole' is supported, got {_describe(model)}")
        fu, fv, pu, pv = _calib_numbers(cam, where, "intrinsics", 4, 4)
        size = _calib_field(cam, where, "resolution")
        if not (isinstance(size, list) and len(size) == 2):
            raise ValueError(f"{where}: field 'resolution': expected [width, height], got {_describe(size)}")
        width, height = (_side(v, where, "resolution") for v in size)
        lenses = {"radtan": ("pinhole", 4), "equidistant": ("fisheye", 4), "none": ("pinhole", 0)}
        name = _calib_field(cam, where, "distortion_model")
        if not isinstance(name, str) or name not in lenses:
            raise ValueError(
                f"{where}: field 'distortion_model': expected one of {', '.join(lenses)}, got {_describe(name)}"
            )
        lens, n = lenses[name]
        D = _calib_numbers(cam, where, "distortion_coeffs", n, n) if n else []
        if not n and cam.get("distortion_coeffs") is not None and any(
                _calib_numbers(cam, where, "distortion_coeffs", 0, _MAX_DISTORTION)):
            raise ValueError(f"{where}: field 'distortion_coeffs': 'none' takes no coefficients")
        K = np.array([[fu, 0.0, pu], [0.0, fv, pv], [0.0, 0.0, 1.0]])
        try:
            return cls(K, width, height, D or None, lens)
        except (ValueError, TypeError) as e:
            raise type(e)(f"{where}: {e}") from None

    @classmethod
    def from_camera_info(cls, msg: Any) -> "Camera":
        """A camera from a ROS ``sensor_msgs/CameraInfo`` (message object, as
        from ``rosbags`` or ``rclpy``/``rospy``, or a dict).

        Reads ``width``, ``height``, ``K``/``k`` (9 values), ``D``/``d`` and
        ``distortion_model`` (``plumb_bob``, ``rational_polynomial``,
        ``equidistant``; an empty model with empty ``D``, or ``plumb_bob`` or
        ``rational_polynomial`` with an empty ``D`` as image_geometry reads
        it, means no distortion).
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
        model, dist = _lens_from_name(str(name), D, "camera_info")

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
            return cls(K, width, height, dist, model)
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
    if key in ("plumb_bob", "rational_polynomial") and not d:
        return "pinhole", None  # as image_geometry reads an empty D: no distortion (some simulators publish it)
    if key == "rational_polynomial" and len(d) != 8:
        raise ValueError(f"{where}: distortion_model 'rational_polynomial' takes 8 coefficients, got {len(d)}")
    if key == "plumb_bob" and len(d) not in (4, 5):
        raise ValueError(f"{where}: distortion_model 'plumb_bob' takes 4 or 5 coefficients, got {len(d)}")
    if model == "fisheye" and len(d) != 4:
        raise ValueError(f"{where}: distortion_model {name!r} takes 4 coefficients (k1..k4), got {len(d)}")
    return model, d


class _CalibrationLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """PyYAML's safe loader with OpenCV's conventions: ``!!opencv-matrix``
    (and ``!!opencv-nd-matrix``) nodes are maps, and YAML 1.2 floats that
    YAML 1.1 reads as strings (``1e-3``, ``1.0e30``) are floats."""


def _construct_map(loader: Any, node: Any) -> Any:
    return loader.construct_mapping(node, deep=True)


def _construct_unique_map(loader: Any, node: Any) -> Any:
    """A map whose keys are all different: PyYAML would keep the last of two
    ``image_width`` entries without a word."""
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if isinstance(key, (str, int, float)) and key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"field {key!r} appears twice", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=True)


for _tag in ("opencv-matrix", "opencv-nd-matrix"):
    _CalibrationLoader.add_constructor(f"tag:yaml.org,2002:{_tag}", _construct_map)
_CalibrationLoader.add_constructor("tag:yaml.org,2002:map", _construct_unique_map)
_CalibrationLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+(?=[eE]))(?:[eE][-+]?[0-9]+)?$"),
    list("-+0123456789."),
)

#: The top-level fields of an OpenCV/ROS calibration file that are read (XML).
_CALIBRATION_FIELDS = ("image_width", "image_height", "camera_matrix", "distortion_coefficients",
                       "distortion_model", "fisheye_model")
#: Largest calibration file read: calibrations take kilobytes, and PyYAML
#: parses about 2 MB a second.
_MAX_CALIBRATION_BYTES = 1 << 20
#: Longest list read from an XML file (``FileNode.at(i)`` walks the list).
_MAX_XML_LIST = 1024


def _read_calibration_file(p: Path, xml: bool = True) -> Any:
    """The document of a calibration file as Python values: YAML (or JSON)
    by PyYAML with :class:`_CalibrationLoader`, OpenCV's ``%YAML:1.0``
    first line read as ``%YAML 1.1``; an XML FileStorage file (when ``xml``)
    by ``cv2.FileStorage``, its calibration fields only."""
    if not p.is_file():
        raise FileNotFoundError(f"camera calibration file not found: {p}")
    size = p.stat().st_size
    if size > _MAX_CALIBRATION_BYTES:
        raise ValueError(f"{p}: {size} bytes, more than a calibration file takes "
                         f"(at most {_MAX_CALIBRATION_BYTES}); is it a calibration?")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{p}: not a text file ({one_line(e)})") from None
    if xml and text.lstrip("\ufeff \t\r\n").startswith("<"):
        return _read_filestorage_xml(p)
    text = re.sub(r"\A(\ufeff?)%YAML[: ]?1\.[0-9]+[ \t]*$", r"\1%YAML 1.1", text, flags=re.MULTILINE)
    try:
        return yaml.load(text, Loader=_CalibrationLoader)
    except yaml.YAMLError as e:
        raise ValueError(f"{p}: not valid YAML ({one_line(e)})") from None


def _read_filestorage_xml(p: Path) -> Dict[str, Any]:
    import cv2

    try:
        fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:  # OpenCV's parser raises either
        reason = str(e.__cause__ or e).strip().splitlines()[-1]
        raise ValueError(f"{p}: not an XML file OpenCV can read ({reason})") from None
    try:
        if not fs.isOpened():
            raise ValueError(f"{p}: not an XML file OpenCV can read")
        doc = {}
        for key in _CALIBRATION_FIELDS:
            node = fs.getNode(key)
            if node is not None and not node.empty() and not node.isNone():
                doc[key] = _node_value(node, f"{p}: field {key!r}")
        return doc
    finally:
        fs.release()


def _node_value(node: Any, where: str) -> Any:
    """A FileNode as Python values (lists of at most ``_MAX_XML_LIST``)."""
    if node.isMap():
        return {k: _node_value(node.getNode(k), where) for k in node.keys()}
    if node.isSeq():
        n = node.size()
        if n > _MAX_XML_LIST:
            raise ValueError(f"{where}: a list of {n} values, more than any calibration field holds")
        return [_node_value(node.at(i), where) for i in range(n)]
    if node.isInt():
        return int(node.real())
    if node.isReal():
        return float(node.real())
    if node.isString():
        return node.string()
    return None


def _check_camera_name(camera: Any) -> None:
    if camera is not None and not isinstance(camera, str):
        raise TypeError(f"camera: expected a camera name such as 'cam0', got {camera!r}")


def _kalibr_cameras(doc: Any) -> List[str]:
    """The Kalibr camera names (``cam0``, ``cam1``, ...) of a document, in order."""
    if not isinstance(doc, dict):
        return []
    names = [n for n in doc if isinstance(n, str) and re.fullmatch(r"cam[0-9]+", n)]
    return sorted(names, key=lambda n: int(n[3:]))


def _describe(v: Any) -> str:
    """What a value of a calibration file is, for error messages."""
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return repr(v)
    if isinstance(v, dict):
        return "a map"
    if isinstance(v, list):
        return "a list"
    return "an empty value" if v is None else f"a {type(v).__name__} ({v})"


def _calib_field(doc: Any, where: str, key: str) -> Any:
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: expected a map of calibration fields, got {_describe(doc)}")
    v = doc.get(key)
    if v is None:
        raise ValueError(f"{where}: missing field {key!r}")
    return v


def _calib_int(doc: Any, where: str, key: str) -> int:
    """An image side: an integer in ``[1, _MAX_SIDE]``."""
    return _side(_calib_field(doc, where, key), where, key)


def _side(v: Any, where: str, key: str) -> int:
    """The value ``v`` of field ``key`` as an image side (see ``_calib_int``)."""
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError(f"{where}: field {key!r}: expected an integer, got {_describe(v)}")
    return integer(f"{where}: field {key!r}", v, 1, _MAX_SIDE)


def _calib_numbers(doc: Any, where: str, key: str, min_size: int, max_size: int) -> List[float]:
    """The numbers of a matrix field: an ``!!opencv-matrix`` or ``{rows,
    cols, data}`` map, or a plain list, of ``min_size`` to ``max_size``
    values."""
    v = _calib_field(doc, where, key)
    shape = None
    if isinstance(v, dict):
        rows, cols = v.get("rows"), v.get("cols")
        if isinstance(rows, int) and isinstance(cols, int):
            shape = (rows, cols)
        if v.get("data") is None:
            raise ValueError(f"{where}: field {key!r} has no 'data'")
        v = v["data"]
        if not isinstance(v, list):
            raise ValueError(f"{where}: field {key!r}: 'data' must be a list of numbers, got {_describe(v)}")
    elif not isinstance(v, list):
        raise ValueError(f"{where}: field {key!r} must be a matrix or a list of numbers, got {_describe(v)}")
    n = len(v)
    if not min_size <= n <= max_size:
        want = f"{max_size}" if min_size == max_size else f"at most {max_size}"
        raise ValueError(f"{where}: field {key!r}: expected {want} values, got {n}")
    if shape is not None and shape[0] * shape[1] != n:
        raise ValueError(f"{where}: field {key!r}: {n} values in 'data' for rows: {shape[0]}, cols: {shape[1]}")
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or (isinstance(x, int) and abs(x) > 1e308):
            raise ValueError(f"{where}: field {key!r}: expected numbers, got {_describe(x)} at index {i}")
    return [float(x) for x in v]


def _calib_model(doc: Dict[str, Any], where: str) -> str:
    """The lens model's name: ``distortion_model``, else OpenCV's
    ``fisheye_model`` flag (0 or 1), else ``"pinhole"``."""
    name = doc.get("distortion_model")
    if name is not None:
        if not isinstance(name, str):
            raise ValueError(f"{where}: field 'distortion_model' must be a string")
        return name
    flag = doc.get("fisheye_model")
    if flag is not None:
        if isinstance(flag, bool) or flag not in (0, 1) or not isinstance(flag, int):
            raise ValueError(f"{where}: field 'fisheye_model': expected 0 or 1, got {_describe(flag)}")
        if flag == 1:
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
