"""travrs.Camera against OpenCV: projection, unprojection, calibration files."""

from __future__ import annotations

import pickle
import types

import cv2
import numpy as np
import pytest

import travrs
from _footprint_reference import cv_undistort_points

K0 = np.array([[520.0, 0.0, 318.2], [0.0, 515.0, 241.7], [0.0, 0.0, 1.0]])


def points_in_view(rng, n, max_tan):
    """Camera-frame points in front of the camera within a cone of half-angle atan(max_tan)."""
    z = rng.uniform(0.2, 20.0, n)
    r = max_tan * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([r * np.cos(a) * z, r * np.sin(a) * z, z])


PINHOLE_DISTORTIONS = [
    [-0.28, 0.07, 0.0012, -0.0008],
    [-0.28, 0.07, 0.0012, -0.0008, -0.01],
    [0.1, -0.05, 0.0, 0.0, 0.01],
    [-0.3, 0.08, 0.001, 0.0005, 0.0, 0.05, 0.01, 0.002],  # rational
]


@pytest.mark.parametrize("D", PINHOLE_DISTORTIONS + [None])
def test_project_matches_cv2(rng, D):
    cam = travrs.Camera(K0, 640, 480, D)
    pts = points_in_view(rng, 2000, 0.75)
    ours = cam.project(pts)
    d = np.zeros(5) if D is None else np.array(D)
    ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K0, d)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-9, rtol=0)


def test_fisheye_project_matches_cv2_with_skew(rng):
    D = np.array([0.04, -0.012, 0.003, -0.0008])
    K = np.array([[280.0, 280.0 * 0.002, 322.0], [0.0, 279.0, 238.0], [0.0, 0.0, 1.0]])
    cam = travrs.Camera(K, 640, 480, D, model="fisheye")
    pts = points_in_view(rng, 2000, 3.0)  # up to 71.6° off-axis
    ours = cam.project(pts)
    K_noskew = K.copy()
    K_noskew[0, 1] = 0.0
    ref, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K_noskew, D, alpha=0.002)
    np.testing.assert_allclose(ours, ref.reshape(-1, 2), atol=1e-9, rtol=0)


@pytest.mark.parametrize("model, D", [("pinhole", d) for d in PINHOLE_DISTORTIONS] + [("fisheye", [0.04, -0.012, 0.003, -0.0008])])
def test_unproject_matches_cv2_and_round_trips(rng, model, D):
    K = K0 if model == "pinhole" else np.array([[300.0, 0, 320.0], [0, 300.0, 240.0], [0, 0, 1.0]])
    cam = travrs.Camera(K, 640, 480, D, model)
    pix = rng.uniform([-0.5, -0.5], [639.5, 479.5], (3000, 2))
    rays = cam.unproject(pix)
    assert rays.shape == (3000, 3) and np.isfinite(rays).all() and (rays[:, 2] == 1).all()
    src = pix.reshape(-1, 1, 2)
    ref = cv_undistort_points(src, K, np.array(D, float), model)
    np.testing.assert_allclose(rays[:, :2], ref.reshape(-1, 2), atol=1e-7)
    # Round trip: pixel -> ray -> pixel.
    np.testing.assert_allclose(cam.project(rays), pix, atol=1e-8)


def test_single_point_shapes():
    cam = travrs.Camera(K0, 640, 480)
    assert cam.project([0.0, 0.0, 1.0]).shape == (2,)
    assert cam.unproject([318.2, 241.7]).shape == (3,)
    np.testing.assert_allclose(cam.unproject([318.2, 241.7]), [0, 0, 1], atol=1e-15)


def test_points_behind_or_outside_the_valid_view_are_nan():
    cam = travrs.Camera(K0, 640, 480, [-0.4, 0.0, 0.0, 0.0])
    # g(r) = r(1 - 0.4 r^2) folds at r = 1/sqrt(1.2): 42.4 degrees.
    assert cam.max_angle == pytest.approx(np.arctan(1 / np.sqrt(1.2)), abs=1e-6)
    out = cam.project([[0.0, 0.0, -1.0], [0.1, 0.1, 0.0], [1.5, 0.0, 1.0], [np.nan, 0, 1], [0.5, 0.0, 1.0]])
    assert np.isnan(out[:4]).all() and np.isfinite(out[4]).all()
    # cv2 folds the r = 1.5 point back into the image; we refuse it.
    ref, _ = cv2.projectPoints(np.array([[[1.5, 0.0, 1.0]]]), np.zeros(3), np.zeros(3), K0, np.array([-0.4, 0, 0, 0.0]))
    assert 0 <= ref[0, 0, 0] < 640
    # The image corners lie beyond the largest distorted radius: no ray.
    assert np.isnan(cam.unproject([[0.0, 0.0], [639.0, 479.0]])).all()
    assert np.isnan(cam.unproject([np.inf, 0.0])).all()


def test_fisheye_valid_view_is_capped_below_90_degrees():
    cam = travrs.Camera(np.array([[200.0, 0, 320], [0, 200.0, 240], [0, 0, 1]]), 640, 480, [0.0] * 4, "fisheye")
    assert cam.max_angle == pytest.approx(np.radians(89.0))
    # theta_d' = 1 - 0.9 theta^2 + ... : folds at 1/sqrt(0.9) rad.
    c2 = travrs.Camera(np.array([[200.0, 0, 320], [0, 200.0, 240], [0, 0, 1]]), 640, 480, [-0.3, 0, 0, 0], "fisheye")
    assert c2.max_angle == pytest.approx(1 / np.sqrt(0.9), abs=1e-6)


def test_rescaled_maps_pixel_centres(rng):
    cam = travrs.Camera(K0, 640, 480, [-0.2, 0.05, 0.0, 0.0, 0.0])
    half = cam.rescaled(320, 240)
    assert type(half) is travrs.Camera and (half.width, half.height) == (320, 240)
    pts = points_in_view(rng, 100, 0.5)
    # A pixel (u, v) of the full image lies at ((u + 0.5)/2 - 0.5, (v + 0.5)/2 - 0.5) in the half image.
    np.testing.assert_allclose(half.project(pts), (cam.project(pts) + 0.5) / 2 - 0.5, atol=1e-9)
    np.testing.assert_array_equal(half.distortion, cam.distortion)
    # Against cv2.resize: a white dot at a full-resolution pixel lands where the rescaled camera says.
    img = np.zeros((480, 640), np.float32)
    img[200:204, 300:304] = 1.0  # centre at (301.5, 201.5)
    small = cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA)
    v, u = np.mgrid[0:240, 0:320]
    centroid = np.array([(u * small).sum(), (v * small).sum()]) / small.sum()
    ray = cam.unproject([301.5, 201.5])
    np.testing.assert_allclose(half.project(ray), centroid, atol=1e-6)
    with pytest.raises(ValueError, match="width"):
        cam.rescaled(0, 240)


def test_pickle_equality_repr():
    cam = travrs.Camera(K0, 640, 480, [-0.2, 0.05, 0.0, 0.0, 0.0])
    back = pickle.loads(pickle.dumps(cam))
    assert type(back) is travrs.Camera and back == cam
    assert cam != travrs.Camera(K0, 640, 480)
    assert "pinhole" in repr(cam) and repr(cam).startswith("Camera(")
    np.testing.assert_array_equal(cam.K, K0)
    assert cam.model == "pinhole" and cam.width == 640 and cam.height == 480


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    "K, match",
    [
        (np.diag([0.0, 500.0, 1.0]), r"^K: expected positive focal lengths"),
        (np.diag([500.0, -500.0, 1.0]), r"^K: expected positive focal lengths"),
        (np.array([[500.0, 0, 1], [0, 500, 1], [0, 0, 2]]), r"^K: expected an upper-triangular"),
        (np.array([[500.0, 0, 1], [3, 500, 1], [0, 0, 1]]), r"^K: expected an upper-triangular"),
        (np.array([[np.nan, 0, 1], [0, 500, 1], [0, 0, 1]]), r"^K: entry \(0, 0\) is NaN"),
        (np.eye(4), r"^K: expected a 3×3"),
    ],
)
def test_bad_K(K, match):
    with pytest.raises(ValueError, match=match):
        travrs.Camera(K, 640, 480)


def test_bad_K_type():
    with pytest.raises(TypeError, match="^K: expected"):
        travrs.Camera([["a", "b", "c"]] * 3, 640, 480)
    with pytest.raises(TypeError, match="^K: expected"):
        travrs.Camera(np.full((3, 3), True), 640, 480)


@pytest.mark.parametrize(
    "D, model, match",
    [
        ([0.1, 0.2, 0.3], "pinhole", r"^distortion: expected 4, 5 or 8"),
        ([0.0] * 6, "pinhole", r"^distortion: expected 4, 5 or 8"),
        ([0.0] * 12, "pinhole", r"thin-prism"),
        ([0.0] * 5, "fisheye", r"^distortion: expected 4 fisheye"),
        ([0.1, np.nan, 0.0, 0.0], "pinhole", r"^distortion: coefficient 1 is NaN"),
        (np.zeros((2, 4)), "pinhole", r"^distortion: expected a 1-D"),
        ([0.0] * 4, "kannala", r"^model: expected \"pinhole\" or \"fisheye\""),
        # Folds at once: no pixel would have a valid ray (projections were all NaN).
        ([1e300, 0.0, 0.0, 0.0], "pinhole", r"^distortion: the lens model is one-to-one only within"),
        ([-1e300, 0.0, 0.0, 0.0], "fisheye", r"^distortion: the lens model is one-to-one only within"),
    ],
)
def test_bad_distortion(D, model, match):
    with pytest.raises(ValueError, match=match):
        travrs.Camera(K0, 640, 480, D, model)


def test_opencv_shaped_distortion_is_accepted():
    d = np.array([[-0.2, 0.05, 0.0, 0.0, 0.0]])  # cv2.calibrateCamera returns 1×5
    assert travrs.Camera(K0, 640, 480, d) == travrs.Camera(K0, 640, 480, d.ravel())
    assert travrs.Camera(K0, 640, 480, d.T).distortion.shape == (5,)


@pytest.mark.parametrize("w, h", [(0, 480), (640, -1), (70000, 480)])
def test_bad_size(w, h):
    with pytest.raises(ValueError, match="width|height"):
        travrs.Camera(K0, w, h)


def test_bad_points():
    cam = travrs.Camera(K0, 640, 480)
    with pytest.raises(ValueError, match=r"^points_camera: expected an N×3"):
        cam.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"^pixels: expected an N×2"):
        cam.unproject(np.zeros((4, 3)))
    with pytest.raises(TypeError, match=r"^pixels"):
        cam.unproject("abc")


# --------------------------------------------------------- calibration files

ROS_YAML = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [520.0, 0.0, 318.2, 0.0, 515.0, 241.7, 0.0, 0.0, 1.0]
distortion_model: {model}
distortion_coefficients:
  rows: 1
  cols: {n}
  data: [{d}]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [500, 0, 320, 0, 0, 500, 240, 0, 0, 0, 1, 0]
"""


def ros_yaml(tmp_path, model="plumb_bob", d=(-0.28, 0.07, 0.0012, -0.0008, 0.0), drop=None):
    text = ROS_YAML.format(model=model, n=len(d), d=", ".join(str(v) for v in d))
    if drop:
        lines = text.splitlines()
        i = next(k for k, l in enumerate(lines) if l.startswith(drop))
        j = i + 1
        while j < len(lines) and lines[j].startswith("  "):
            j += 1
        text = "\n".join(lines[:i] + lines[j:]) + "\n"
    p = tmp_path / "cam.yaml"
    p.write_text(text)
    return p


def test_ros_camera_calibration_yaml(tmp_path):
    cam = travrs.Camera.from_opencv_yaml(ros_yaml(tmp_path))
    assert type(cam) is travrs.Camera
    assert cam == travrs.Camera(K0, 640, 480, [-0.28, 0.07, 0.0012, -0.0008, 0.0])
    fish = travrs.Camera.from_opencv_yaml(ros_yaml(tmp_path, "equidistant", (0.04, -0.01, 0.003, -0.001)))
    assert fish.model == "fisheye" and fish.distortion.tolist() == [0.04, -0.01, 0.003, -0.001]
    rat = travrs.Camera.from_opencv_yaml(ros_yaml(tmp_path, "rational_polynomial", (-0.3, 0.08, 0, 0, 0, 0.05, 0.01, 0.002)))
    assert rat.distortion.shape == (8,)


def test_opencv_filestorage_yaml(tmp_path):
    """The layout written by OpenCV's calibration sample: !!opencv-matrix nodes."""
    D = np.array([[-0.28], [0.07], [0.0012], [-0.0008], [0.0]])
    p = tmp_path / "opencv.yml"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K0)
    fs.write("distortion_coefficients", D)
    fs.release()
    assert "!!opencv-matrix" in p.read_text()
    cam = travrs.Camera.from_opencv_yaml(p)
    assert cam == travrs.Camera(K0, 640, 480, D.ravel())
    # The fisheye flag of OpenCV's calibration tutorial.
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    for k, v in [("image_width", 640), ("image_height", 480), ("fisheye_model", 1), ("camera_matrix", K0), ("distortion_coefficients", D[:4])]:
        fs.write(k, v)
    fs.release()
    assert travrs.Camera.from_opencv_yaml(p).model == "fisheye"


@pytest.mark.parametrize("suffix", [".xml", ".json"])
def test_opencv_filestorage_xml_and_json(tmp_path, suffix):
    """OpenCV's other FileStorage formats: XML (read by OpenCV) and JSON (a
    subset of YAML)."""
    D = np.array([[-0.28], [0.07], [0.0012], [-0.0008], [0.0]])
    p = tmp_path / f"opencv{suffix}"
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    for k, v in [("image_width", 640), ("image_height", 480), ("camera_matrix", K0), ("distortion_coefficients", D)]:
        fs.write(k, v)
    fs.release()
    assert travrs.Camera.from_opencv_yaml(p) == travrs.Camera(K0, 640, 480, D.ravel())


def test_yaml_floats_in_every_spelling(tmp_path):
    """YAML 1.1 (PyYAML's default) reads 1e-3 and 2.5e2 as strings; they are
    numbers, as in YAML 1.2 and OpenCV."""
    p = simple_yaml(tmp_path, K="[5.2e2, 0, 318.2, 0, 515., 2.417E+2, 0, 0, 1]", D="[-2.8e-1, 7e-2, 1.2e-3, -8E-4, 0]")
    cam = travrs.Camera.from_opencv_yaml(p)
    np.testing.assert_array_equal(cam.K, K0)
    np.testing.assert_array_equal(cam.distortion, [-0.28, 0.07, 0.0012, -0.0008, 0.0])


@pytest.mark.parametrize("drop", ["image_width", "image_height", "camera_matrix", "distortion_coefficients"])
def test_yaml_missing_field(tmp_path, drop):
    with pytest.raises(ValueError, match=f"missing field '{drop}'"):
        travrs.Camera.from_opencv_yaml(ros_yaml(tmp_path, drop=drop))


def test_yaml_errors(tmp_path):
    with pytest.raises(FileNotFoundError):
        travrs.Camera.from_opencv_yaml(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("camera_matrix: [1, 2\n  ]]] : :\n")
    with pytest.raises(ValueError, match="bad.yaml"):
        travrs.Camera.from_opencv_yaml(bad)
    with pytest.raises(ValueError, match="'inverse_brown_conrady' is not supported"):
        travrs.Camera.from_opencv_yaml(ros_yaml(tmp_path, "inverse_brown_conrady"))
    with pytest.raises(ValueError, match="plumb_bob' takes 4 or 5"):
        travrs.Camera.from_opencv_yaml(ros_yaml(tmp_path, "plumb_bob", (0.1, 0.2, 0.3)))
    p = ros_yaml(tmp_path)
    p.write_text(p.read_text().replace("data: [520.0, 0.0, 318.2, 0.0, 515.0, 241.7, 0.0, 0.0, 1.0]", "data: [520.0, 0.0, 318.2]"))
    with pytest.raises(ValueError, match="'camera_matrix': expected 9 values, got 3"):
        travrs.Camera.from_opencv_yaml(p)
    p.write_text(ros_yaml(tmp_path).read_text().replace("520.0", "-520.0"))
    with pytest.raises(ValueError, match="cam.yaml: K: expected positive focal"):
        travrs.Camera.from_opencv_yaml(p)


# ---------------------------------------------------------------- CameraInfo

INFO = {
    "width": 640,
    "height": 480,
    "distortion_model": "plumb_bob",
    "d": [-0.28, 0.07, 0.0012, -0.0008, 0.0],
    "k": K0.ravel().tolist(),
    "binning_x": 0,
    "binning_y": 0,
    "roi": {"x_offset": 0, "y_offset": 0, "width": 0, "height": 0, "do_rectify": False},
}


def test_camera_info_ros2_dict_and_ros1_object():
    want = travrs.Camera(K0, 640, 480, INFO["d"])
    assert travrs.Camera.from_camera_info(INFO) == want
    ros1 = types.SimpleNamespace(width=640, height=480, distortion_model="plumb_bob", D=tuple(INFO["d"]), K=tuple(INFO["k"]))
    assert travrs.Camera.from_camera_info(ros1) == want


def test_camera_info_with_a_named_model_and_empty_d_has_no_distortion():
    # image_geometry reads an empty D as no distortion (simulators publish it); it was refused.
    for model in ("plumb_bob", "rational_polynomial"):
        cam = travrs.Camera.from_camera_info({**INFO, "distortion_model": model, "d": []})
        assert cam == travrs.Camera(K0, 640, 480)
        np.testing.assert_allclose(cam.project(np.array([[0.1, -0.2, 2.0]])), [[K0[0, 0] * 0.05 + K0[0, 2],
                                                                                 K0[1, 1] * -0.1 + K0[1, 2]]])
    with pytest.raises(ValueError, match="takes 4 coefficients"):  # zero coefficients are not pinhole there
        travrs.Camera.from_camera_info({**INFO, "distortion_model": "equidistant", "d": []})


def test_camera_info_from_rosbags_messages():
    typesys = pytest.importorskip("rosbags.typesys")
    for store, upper in [(typesys.Stores.ROS2_HUMBLE, False), (typesys.Stores.ROS1_NOETIC, True)]:
        ts = typesys.get_typestore(store)
        Info = ts.types["sensor_msgs/msg/CameraInfo"]
        Header = ts.types["std_msgs/msg/Header"]
        Roi = ts.types["sensor_msgs/msg/RegionOfInterest"]
        Time = ts.types["builtin_interfaces/msg/Time"]
        hdr = Header(seq=0, stamp=Time(sec=0, nanosec=0), frame_id="cam") if upper else Header(stamp=Time(sec=0, nanosec=0), frame_id="cam")
        arrays = dict(
            D=np.array([0.04, -0.01, 0.003, -0.001]), K=K0.ravel(), R=np.eye(3).ravel(), P=np.zeros(12),
        )
        if not upper:
            arrays = {k.lower(): v for k, v in arrays.items()}
        msg = Info(header=hdr, height=480, width=640, distortion_model="equidistant", binning_x=0, binning_y=0,
                   roi=Roi(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False), **arrays)
        cam = travrs.Camera.from_camera_info(msg)
        assert cam == travrs.Camera(K0, 640, 480, [0.04, -0.01, 0.003, -0.001], "fisheye")


def test_camera_info_binning_and_roi():
    info = dict(INFO, binning_x=2, binning_y=2)
    cam = travrs.Camera.from_camera_info(info)
    assert (cam.width, cam.height) == (320, 240)
    full = travrs.Camera(K0, 640, 480, INFO["d"])
    np.testing.assert_allclose(cam.K, full.rescaled(320, 240).K)
    roi = dict(INFO, roi={"x_offset": 100, "y_offset": 50, "width": 320, "height": 240, "do_rectify": False})
    cam = travrs.Camera.from_camera_info(roi)
    assert (cam.width, cam.height) == (320, 240)
    # A point at full-image pixel (u, v) is at (u - 100, v - 50) in the ROI image.
    p = np.array([0.1, -0.05, 2.0])
    np.testing.assert_allclose(cam.project(p), full.project(p) - [100, 50], atol=1e-9)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"k": None}, r"missing field 'k' / 'K'"),
        ({"d": None}, r"missing field 'd' / 'D'"),
        ({"distortion_model": None}, r"missing field 'distortion_model'"),
        ({"width": None}, r"missing field 'width'"),
        ({"width": 0, "height": 0}, r"uncalibrated"),
        ({"distortion_model": "inverse_brown_conrady"}, r"'inverse_brown_conrady' is not supported"),
        ({"distortion_model": "rational_polynomial"}, r"rational_polynomial' takes 8"),
        ({"distortion_model": "equidistant"}, r"takes 4 coefficients"),
        ({"distortion_model": ""}, r"without a distortion_model"),
        ({"k": [1.0] * 6}, r"k/K: expected 9 values"),
        ({"k": [0.0] * 9}, r"camera_info: K: expected positive focal"),
    ],
)
def test_camera_info_errors(change, match):
    info = {k: v for k, v in INFO.items()}
    for k, v in change.items():
        if v is None:
            del info[k]
        else:
            info[k] = v
    with pytest.raises(ValueError, match=match):
        travrs.Camera.from_camera_info(info)


def test_camera_info_without_distortion():
    info = dict(INFO, distortion_model="", d=[])
    assert travrs.Camera.from_camera_info(info) == travrs.Camera(K0, 640, 480)


# ------------------------------------------- malformed calibration files

SIMPLE_YAML = """image_width: {w}
image_height: 480
camera_matrix: {K}
distortion_coefficients: {D}
"""
K_LIST = "[520.0, 0.0, 318.2, 0.0, 515.0, 241.7, 0.0, 0.0, 1.0]"


def simple_yaml(tmp_path, w="640", K=K_LIST, D="[0, 0, 0, 0, 0]", extra=""):
    p = tmp_path / "cam.yaml"
    p.write_text(SIMPLE_YAML.format(w=w, K=K, D=D) + extra)
    return p


@pytest.mark.parametrize(
    "K, D, match",
    [
        ('{rows: 3, cols: 3, data: ["520", 0, 318.2, 0, 515, 241.7, 0, 0, 1]}', "[0, 0, 0, 0, 0]",
         r"'camera_matrix': expected numbers, got '520' at index 0"),
        ("[520, 0, {a: 1}, 0, 515, 241.7, 0, 0, 1]", "[0, 0, 0, 0, 0]", r"'camera_matrix': expected numbers, got a map at index 2"),
        ("[520, 0, [318.2], 0, 515, 241.7, 0, 0, 1]", "[0, 0, 0, 0, 0]", r"'camera_matrix': expected numbers, got a list at index 2"),
        (K_LIST, "[0, 0, x, 0, 0]", r"'distortion_coefficients': expected numbers, got 'x' at index 2"),
        (K_LIST, "abc", r"'distortion_coefficients' must be a matrix or a list of numbers, got 'abc'"),
    ],
)
def test_yaml_matrix_entries_must_be_numbers(tmp_path, K, D, match):
    """OpenCV's FileNode.real() of a string or a map is DBL_MAX: such entries are refused, not read as 1.8e308."""
    with pytest.raises(ValueError, match=r"cam\.yaml: field " + match):
        travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, K=K, D=D))


@pytest.mark.parametrize("flag", ['"no"', ".nan", "0.5", "2", "{a: 1}"])
def test_yaml_fisheye_model_must_be_0_or_1(tmp_path, flag):
    p = simple_yaml(tmp_path, D="[0, 0, 0, 0]", extra=f"fisheye_model: {flag}\n")
    with pytest.raises(ValueError, match=r"cam\.yaml: field 'fisheye_model': expected 0 or 1"):
        travrs.Camera.from_opencv_yaml(p)
    assert travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, D="[0, 0, 0, 0]", extra="fisheye_model: 0\n")).model == "pinhole"


def test_yaml_oversized_lists_and_files_are_refused(tmp_path, monkeypatch):
    """A list longer than its field can be is refused with its length; a file
    larger than a calibration takes is refused before it is parsed."""
    from travrs import camera

    big = "[" + ", ".join(["0"] * 50_000) + "]"
    for K, D, match in [(K_LIST, big, r"'distortion_coefficients': expected at most 14 values, got 50000"),
                        (big, "[0, 0, 0, 0, 0]", r"'camera_matrix': expected 9 values, got 50000")]:
        with pytest.raises(ValueError, match=r"cam\.yaml: field " + match):
            travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, K=K, D=D))
    p = simple_yaml(tmp_path)
    monkeypatch.setattr(camera, "_MAX_CALIBRATION_BYTES", p.stat().st_size - 1)
    with pytest.raises(ValueError, match=rf"cam\.yaml: {p.stat().st_size} bytes, more than a calibration file takes"):
        travrs.Camera.from_opencv_yaml(p)
    with pytest.raises(ValueError, match="more than a calibration file takes"):
        travrs.Camera.from_kalibr_yaml(p)


@pytest.mark.parametrize(
    "K, match",
    [
        ("{rows: 3, cols: 3}", r"'camera_matrix' has no 'data'"),
        ("!!opencv-matrix\n  rows: 3\n  cols: 3\n  dt: d", r"'camera_matrix' has no 'data'"),
        ("{rows: 3, cols: 3, data: 5}", r"'camera_matrix': 'data' must be a list of numbers, got 5"),
        ("{rows: 2, cols: 2, data: " + K_LIST + "}", r"'camera_matrix': 9 values in 'data' for rows: 2, cols: 2"),
    ],
)
def test_yaml_matrix_without_data_or_with_the_wrong_shape(tmp_path, K, match):
    with pytest.raises(ValueError, match=r"cam\.yaml: field " + match):
        travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, K=K))


@pytest.mark.parametrize("w, got", [(".nan", "nan"), (".inf", "inf"), ("1.0e30", "1e\\+30"), ("640.0", "640.0"),
                                    ("true", "a boolean"), ('"640"', "'640'"), ("[640]", "a list")])
def test_yaml_image_size_must_be_an_integer(tmp_path, w, got):
    with pytest.raises(ValueError, match=rf"cam\.yaml: field 'image_width': expected an integer, got {got}"):
        travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, w=w))


@pytest.mark.parametrize(
    "extra, K, match",
    [
        ("image_width: 320\n", K_LIST, r"not valid YAML \(field 'image_width' appears twice"),
        ("", "[1" + "0" * 400 + ", 0, 318.2, 0, 515, 241.7, 0, 0, 1]", r"field 'camera_matrix': expected numbers, got 10+ at index 0"),
        ("", "[520, 0, 318.2, 0, 515, 241.7, 0, 0, 2001-12-14]", r"field 'camera_matrix': expected numbers, got a date \(2001-12-14\)"),
        ("", "[.inf, 0, 318.2, 0, 515, 241.7, 0, 0, 1]", r"K: entry \(0, 0\) is inf"),
    ],
)
def test_yaml_duplicates_and_values_no_float_holds(tmp_path, extra, K, match):
    """A field given twice is refused (PyYAML alone keeps the last); a number
    beyond float64, a date or an infinity is not a matrix entry."""
    with pytest.raises(ValueError, match=r"cam\.yaml: " + match):
        travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, K=K, extra=extra))


def test_yaml_image_size_range(tmp_path):
    with pytest.raises(ValueError, match=r"cam\.yaml: field 'image_width': expected an integer in \[1, 65536\], got 5000000000"):
        travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, w="5000000000"))
    # 2**32 + 640: OpenCV 4 reads it as 640 (32-bit integers).
    with pytest.raises(ValueError, match=r"cam\.yaml: field 'image_width': expected an integer in \[1, 65536\], got 4294967936"):
        travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, w="4294967936"))
    # A genuine 1-pixel side is an integer, not a boolean.
    assert travrs.Camera.from_opencv_yaml(simple_yaml(tmp_path, w="1")).width == 1


# ------------------------------------------------- malformed CameraInfo

@pytest.mark.parametrize(
    "change, error, match",
    [
        ({"width": 640.7}, TypeError, r"field 'width': expected an integer, got 640.7"),
        ({"width": True}, TypeError, r"field 'width': expected an integer, got True"),
        ({"height": np.float64(480.0)}, TypeError, r"field 'height': expected an integer"),
        ({"width": float("inf")}, TypeError, r"field 'width': expected an integer, got inf"),
        ({"width": 2**70}, ValueError, r"field 'width': expected an integer in \[0, 4294967295\]"),
        ({"binning_x": 2.5}, TypeError, r"field 'binning_x': expected an integer, got 2.5"),
        ({"binning_y": float("nan")}, TypeError, r"field 'binning_y': expected an integer, got nan"),
        ({"binning_x": -2}, ValueError, r"field 'binning_x': expected an integer in \[0, 4294967295\], got -2"),
        ({"binning_x": 1000}, ValueError, r"binning 1000×1 is larger than the 640×480 image"),
        ({"roi": {"x_offset": 0, "y_offset": 0, "width": float("nan"), "height": 240}}, TypeError,
         r"field 'roi.width': expected an integer, got nan"),
        ({"roi": {"x_offset": 10.5, "y_offset": 0, "width": 320, "height": 240}}, TypeError,
         r"field 'roi.x_offset': expected an integer, got 10.5"),
        ({"roi": {"x_offset": 600, "y_offset": 400, "width": 320, "height": 240}}, ValueError,
         r"roi 320×240 at \(600, 400\) does not lie inside the 640×480 image"),
        ({"roi": {"x_offset": 0, "y_offset": 0, "width": 1280, "height": 960}}, ValueError,
         r"roi 1280×960 at \(0, 0\) does not lie inside the 640×480 image"),
        ({"roi": {"x_offset": 1, "y_offset": 0, "width": 640, "height": 480}}, ValueError,
         r"roi 640×480 at \(1, 0\) does not lie inside"),
        # A ROI of another kind was read as no ROI.
        ({"roi": "320x240"}, TypeError, r"field 'roi': expected a RegionOfInterest"),
        ({"roi": [0, 0, 320, 240]}, TypeError, r"field 'roi': expected a RegionOfInterest"),
    ],
)
def test_camera_info_integers_and_roi_are_checked(change, error, match):
    with pytest.raises(error, match=r"camera_info: " + match):
        travrs.Camera.from_camera_info(dict(INFO, **change))


def test_camera_info_roi_at_the_image_corner_and_numpy_integers():
    roi = {"x_offset": np.uint32(320), "y_offset": 240, "width": 320, "height": np.int64(240)}
    cam = travrs.Camera.from_camera_info(dict(INFO, width=np.uint32(640), roi=roi))
    assert (cam.width, cam.height) == (320, 240)
    np.testing.assert_allclose(cam.K[:2, 2], K0[:2, 2] - [320, 240])


# ---------------------------------------------------------------- Kalibr camera chains

# EuRoC MAV's published camera chain, in the block style Kalibr's YAML writer (PyYAML) uses.
EUROC_CAMCHAIN = """\
cam0:
  T_cam_imu:
  - [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975]
  - [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768]
  - [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.999997256477881, 0.002312067192424, 0.000376008102415, -0.110073808127187]
  - [-0.002317135723281, 0.999898048506644, 0.014089835846648, 0.000399121547014]
  - [-0.000343393120525, -0.014090668452714, 0.999900662637729, -0.000853702503357]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


def kalibr_file(tmp_path, text):
    p = tmp_path / "camchain.yaml"
    p.write_text(text)
    return p


def one_camera(**fields):
    cam = {"camera_model": "pinhole", "intrinsics": [400.0, 410.0, 320.5, 240.5], "resolution": [640, 480],
           "distortion_model": "radtan", "distortion_coeffs": [-0.2, 0.05, 0.001, -0.002]}
    cam.update(fields)
    return "cam0:\n" + "".join(f"  {k}: {v}\n" for k, v in cam.items() if v is not None)


def test_kalibr_camchain_matches_opencv_projection(tmp_path, rng):
    p = kalibr_file(tmp_path, EUROC_CAMCHAIN)
    cam1 = travrs.Camera.from_kalibr_yaml(p, "cam1")
    K = np.array([[457.587, 0, 379.999], [0, 456.134, 255.238], [0, 0, 1]])
    D = np.array([-0.28368365, 0.07451284, -0.00010473, -3.55590700e-05])
    assert (cam1.width, cam1.height, cam1.model) == (752, 480, "pinhole")
    np.testing.assert_array_equal(cam1.K, K)
    np.testing.assert_array_equal(cam1.distortion[:4], D)
    # radtan's [k1, k2, r1, r2] is OpenCV's [k1, k2, p1, p2]: the same projection.
    pts = np.column_stack([rng.uniform(-0.5, 0.5, (200, 2)), np.ones(200)]) * rng.uniform(1, 5, (200, 1))
    ref, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(cam1.project(pts), ref.reshape(-1, 2), atol=1e-9)
    assert travrs.Camera.from_kalibr_yaml(p, "cam0").K[0, 0] == 458.654


def test_kalibr_equidistant_and_none(tmp_path, rng):
    D = [0.01, -0.002, 0.0005, -0.0001]
    cam = travrs.Camera.from_kalibr_yaml(kalibr_file(tmp_path, one_camera(distortion_model="equidistant",
                                                                            distortion_coeffs=D)))
    assert cam.model == "fisheye"
    K = np.array([[400.0, 0, 320.5], [0, 410.0, 240.5], [0, 0, 1]])
    pts = np.column_stack([rng.uniform(-0.5, 0.5, (200, 2)), np.ones(200)])
    ref, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(D))
    np.testing.assert_allclose(cam.project(pts), ref.reshape(-1, 2), atol=1e-9)
    for coeffs in ("[]", "[0, 0, 0, 0]", None):
        cam = travrs.Camera.from_kalibr_yaml(kalibr_file(tmp_path, one_camera(distortion_model="none",
                                                                                distortion_coeffs=coeffs)))
        assert cam.model == "pinhole" and not np.any(cam.distortion)
        np.testing.assert_allclose(cam.project([[0.1, 0.2, 1.0]]), [[360.5, 322.5]])


@pytest.mark.parametrize(
    "text, camera, match",
    [
        (EUROC_CAMCHAIN, None, r"holds cameras cam0, cam1: say which one"),
        (EUROC_CAMCHAIN, "cam2", r"no camera 'cam2'; the file holds cam0, cam1"),
        ("image_width: 640\n", None, r"no camera \(cam0, cam1, \.\.\.\) in this file"),
        ("cam0: [1, 2\n", None, r"not valid YAML"),
        ("cam0: {camera_model: pinhole}\ncam0: {}\n", None, r"not valid YAML \(field .cam0. appears twice"),
        ("cam0: 5\n", None, r"cam0: expected a map"),
        (one_camera(camera_model="omni"), None, r"'camera_model': only 'pinhole' is supported, got 'omni'"),
        (one_camera(distortion_model="fov", distortion_coeffs="[0.9]"), None,
         r"'distortion_model': expected one of radtan, equidistant, none, got 'fov'"),
        (one_camera(distortion_coeffs="[0.1, 0.2]"), None, r"'distortion_coeffs': expected 4 values, got 2"),
        (one_camera(distortion_model="none", distortion_coeffs="[0.1, 0, 0, 0]"), None,
         r"'none' takes no coefficients"),
        (one_camera(intrinsics="[400, 410, '320', 240]"), None, r"'intrinsics': expected numbers, got '320' at index 2"),
        (one_camera(intrinsics="[400, 410, true, 240]"), None, r"'intrinsics': expected numbers, got a boolean at index 2"),
        (one_camera(resolution="[640.0, 480]"), None, r"'resolution': expected an integer, got 640.0"),
        (one_camera(resolution="[640]"), None, r"'resolution': expected \[width, height\], got a list"),
        (one_camera(resolution="[640, 0]"), None, r"'resolution': expected an integer in \[1, 65536\], got 0"),
        (one_camera(intrinsics=None), None, r"cam0: missing field 'intrinsics'"),
        (one_camera(intrinsics="[-400, 410, 320, 240]"), None, r"cam0: K: expected positive focal lengths"),
    ],
)
def test_kalibr_errors_name_the_field(tmp_path, text, camera, match):
    with pytest.raises(ValueError, match=match):
        travrs.Camera.from_kalibr_yaml(kalibr_file(tmp_path, text), camera)


def test_kalibr_missing_file_and_bad_camera_name(tmp_path):
    with pytest.raises(FileNotFoundError):
        travrs.Camera.from_kalibr_yaml(tmp_path / "none.yaml")
    with pytest.raises(TypeError, match="camera: expected a camera name"):
        travrs.Camera.from_kalibr_yaml(kalibr_file(tmp_path, EUROC_CAMCHAIN), 0)
