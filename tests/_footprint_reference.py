"""Independent references for the footprint tests: OpenCV for the lenses,
matplotlib for point-in-polygon, NumPy for the geometry. Nothing here calls
travrs, so the tests compare travrs against it.

Conventions (docs/footprint.md): world z up, ground z = 0; pose (x, y, yaw);
optical frame x right, y down, z forward; pixel centres at integer (u, v).
"""

from __future__ import annotations

from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np
from matplotlib.path import Path as MplPath

CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-9)


def camera_rotation(yaw: float, pitch: float, roll: float = 0.0) -> np.ndarray:
    """R_world_camera for a camera whose optical axis has heading ``yaw`` and
    points ``pitch`` radians below the horizon, rolled by ``roll`` about it.
    Built from the axes: z = forward, x = right = z × up, y = down = z × x."""
    f = np.array([np.cos(yaw) * np.cos(pitch), np.sin(yaw) * np.cos(pitch), -np.sin(pitch)])
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    # Roll: rotate right/down about the forward axis.
    c, s = np.cos(roll), np.sin(roll)
    r, d = c * r + s * d, -s * r + c * d
    return np.column_stack([r, d, f])


def transform(R: np.ndarray, t: Sequence[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def footprint_polygons(path: np.ndarray, width: float, length: float) -> List[np.ndarray]:
    """The footprint of the conventions: consecutive-pose quads joining the
    side points, plus the body rectangle at each pose when length > 0."""
    path = np.asarray(path, float).reshape(-1, 3)
    hw, hl = width / 2, length / 2
    polys = []
    head = np.stack([np.cos(path[:, 2]), np.sin(path[:, 2])], 1)
    left = np.stack([-np.sin(path[:, 2]), np.cos(path[:, 2])], 1)
    L = path[:, :2] + hw * left
    R = path[:, :2] - hw * left
    for i in range(len(path) - 1):
        polys.append(np.array([L[i], L[i + 1], R[i + 1], R[i]]))
    if length > 0:
        for p, h, n in zip(path[:, :2], head, left):
            polys.append(np.array([p + hl * h + hw * n, p - hl * h + hw * n, p - hl * h - hw * n, p + hl * h - hw * n]))
    return polys


def inside_any(polys: Sequence[np.ndarray], xy: np.ndarray) -> np.ndarray:
    """Union point-in-polygon test (matplotlib), with a bounding-box prefilter."""
    out = np.zeros(len(xy), bool)
    for poly in polys:
        lo, hi = poly.min(0), poly.max(0)
        cand = np.flatnonzero(~out & (xy[:, 0] >= lo[0]) & (xy[:, 0] <= hi[0]) & (xy[:, 1] >= lo[1]) & (xy[:, 1] <= hi[1]))
        if cand.size:
            out[cand] = MplPath(poly).contains_points(xy[cand])
    return out


def cv_undistort_points(src: np.ndarray, K: np.ndarray, d: np.ndarray, model: str) -> np.ndarray:
    """``cv2.(fisheye.)undistortPoints`` with ``CRITERIA``, on every OpenCV
    the package supports: ``undistortPoints(criteria=)`` is OpenCV 5's (4.x
    has ``undistortPointsIter``), ``fisheye.undistortPoints(criteria=)``
    came in 4.6 (before, its own fixed iteration)."""
    if model == "fisheye":
        try:
            return cv2.fisheye.undistortPoints(src, K, d, criteria=CRITERIA)
        except (TypeError, cv2.error):  # OpenCV < 4.6 (4.5.5 raises cv2.error)
            return cv2.fisheye.undistortPoints(src, K, d)
    try:
        return cv2.undistortPoints(src, K, d, criteria=CRITERIA)
    except (TypeError, cv2.error):  # OpenCV 4.x: no criteria overload
        return cv2.undistortPointsIter(src, K, d, None, None, CRITERIA)


def undistort(pixels: np.ndarray, K: np.ndarray, D: Optional[np.ndarray], model: str) -> np.ndarray:
    """Normalised coordinates (x, y) of pixels, by OpenCV, iterated to convergence."""
    src = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    if model == "fisheye":
        d = np.zeros(4) if D is None else np.asarray(D, float)
    else:
        d = np.zeros(5) if D is None else np.asarray(D, float)
    return cv_undistort_points(src, K, d, model).reshape(-1, 2)


def project(points: np.ndarray, K: np.ndarray, D: Optional[np.ndarray], model: str) -> np.ndarray:
    """OpenCV projection of camera-frame points (identity pose)."""
    obj = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 1, 3)
    rvec = np.zeros((3, 1))
    tvec = np.zeros((3, 1))
    if model == "fisheye":
        d = np.zeros(4) if D is None else np.asarray(D, float)
        img, _ = cv2.fisheye.projectPoints(obj, rvec, tvec, K, d)
    else:
        d = np.zeros(5) if D is None else np.asarray(D, float)
        img, _ = cv2.projectPoints(obj, rvec, tvec, K, d)
    return img.reshape(-1, 2)


def reference_mask(K, D, model, width, height, T_world_camera, polys) -> Tuple[np.ndarray, np.ndarray]:
    """Exact footprint mask by ray casting: each pixel centre's ray (from
    OpenCV's undistortion) is intersected with the ground and the hit point
    tested against the polygons. Returns (mask, trusted): ``trusted`` marks
    pixels where OpenCV's undistortion re-projects to the pixel within
    1e-3 px (the iteration converged)."""
    v, u = np.mgrid[0:height, 0:width]
    pix = np.stack([u.ravel(), v.ravel()], 1).astype(np.float64)
    xy = undistort(pix, K, D, model)
    back = project(np.column_stack([xy, np.ones(len(xy))]), K, D, model)
    trusted = np.linalg.norm(back - pix, axis=1) < 1e-3
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    rays = np.column_stack([xy, np.ones(len(xy))]) @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -t[2] / rays[:, 2]
    hit = np.isfinite(s) & (s > 0)
    ground = t[:2] + s[hit, None] * rays[hit, :2]
    mask = np.zeros(len(pix), bool)
    mask[np.flatnonzero(hit)] = inside_any(polys, ground)
    return mask.reshape(height, width), trusted.reshape(height, width)


def lattice_points(polys: Sequence[np.ndarray], spacing: float) -> np.ndarray:
    """Centres ((i + ½)s, (j + ½)s) of the world-anchored lattice inside the polygons."""
    if not polys:
        return np.zeros((0, 2))
    allv = np.concatenate(polys)
    lo = np.ceil(allv.min(0) / spacing - 0.5).astype(int)
    hi = np.floor(allv.max(0) / spacing - 0.5).astype(int)
    j, i = np.mgrid[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1]
    pts = np.stack([(i.ravel() + 0.5) * spacing, (j.ravel() + 0.5) * spacing], 1)
    return pts[inside_any(polys, pts)]


def reference_visible(K, D, model, width, height, T_world_camera, ground_xy) -> np.ndarray:
    """Which ground points a camera sees, by OpenCV: in front (z > 0), projected
    onto the image area [−0.5, W−0.5) × [−0.5, H−0.5), and not folded: undistorting
    the projected pixel gives back the point's own ray (a point beyond the lens's
    valid field of view lands on a pixel whose ray is another one)."""
    pw = np.column_stack([ground_xy, np.zeros(len(ground_xy))])
    R, t = T_world_camera[:3, :3], T_world_camera[:3, 3]
    pc = (pw - t) @ R
    front = pc[:, 2] > 0
    out = np.zeros(len(pw), bool)
    if not front.any():
        return out
    pcf = pc[front]
    uv = project(pcf, K, D, model)
    on = (uv[:, 0] >= -0.5) & (uv[:, 0] < width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] < height - 0.5)
    ray = undistort(uv, K, D, model)
    same = np.linalg.norm(ray - pcf[:, :2] / pcf[:, 2:3], axis=1) < 1e-6 * (1 + np.linalg.norm(ray, axis=1))
    out[np.flatnonzero(front)] = on & same
    return out


def iou(a: np.ndarray, b: np.ndarray) -> float:
    u = np.logical_or(a, b).sum()
    return 1.0 if u == 0 else float(np.logical_and(a, b).sum() / u)
