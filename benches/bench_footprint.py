"""Footprint supervision benchmarks: viewpoint selection over L = 150 nodes,
footprint projection against the OpenCV ways of doing it, the patch-grid
kernels, and the trajectory memory's size.

    .venv/bin/python benches/bench_footprint.py [--repeat N]

Timings are medians of round-robin runs in one process (benches/common.py);
ratios compare alternatives on the same inputs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benches"))
sys.path.insert(0, str(ROOT / "tests"))

import travrs  # noqa: E402
from common import interleaved_times, median_time, print_table  # noqa: E402
from _footprint_reference import footprint_polygons, iou, reference_mask  # noqa: E402

K = np.array([[520.0, 0.0, 319.5], [0.0, 520.0, 239.5], [0.0, 0.0, 1.0]])
D = [-0.28, 0.07, 0.0012, -0.0008, 0.0]
MOUNT = travrs.forward_camera_mount(0.6, pitch=0.45, x=0.2)
WIDTH, LENGTH = 0.6, 0.4


def ms(t: float) -> float:
    return t * 1e3


def selection(repeat: int) -> None:
    cam = travrs.Camera(K, 640, 480, D)
    # Typical: 15 m of gently curving drive, a node every 0.1 m, footprint = the last 0.5 m.
    mem = travrs.TrajectoryMemory(max_nodes=150, spacing=0.1)
    s = np.arange(0, 15.05, 0.1)
    yaw = 0.05 * s
    xy = np.cumsum(np.stack([np.cos(yaw), np.sin(yaw)], 1) * 0.1, 0)
    feats = np.zeros((30, 40, 384), np.float32)
    for p in np.column_stack([xy, yaw]):
        mem.add(p, travrs.world_from_base(p) @ MOUNT, cam, feats, force=True)
    mem = _last(mem, 150)
    path, first = mem.recent_path(0.5)
    typical = lambda: mem.select_viewpoint(path, WIDTH, LENGTH, older_than=first)  # noqa: E731
    authors = lambda: mem.select_viewpoint(path, WIDTH, LENGTH, older_than=first, rule="authors")  # noqa: E731

    # Worst case: 150 nodes at one pose whose view misses ~8 % of a footprint at
    # its left edge (the last points in lattice order), so that every node is
    # tested almost to the end and none passes.
    worst_mem = travrs.TrajectoryMemory(max_nodes=150, spacing=0.0)
    pose = np.array([0.0, 0.0, 0.0])
    T = travrs.world_from_base(pose) @ MOUNT
    for _ in range(150):
        worst_mem.add(pose, T, cam, feats[:1, :1], force=True)
    y = _offset_for_fraction(cam, T, 0.92)
    wpath = np.array([[1.5, y, 0.0], [2.0, y, 0.0]])
    worst = lambda: worst_mem.select_viewpoint(wpath, WIDTH, LENGTH, older_than=10**9)  # noqa: E731
    assert worst() is None

    n_pts = len(travrs.footprint_sample_points(path, WIDTH, LENGTH))
    n_wpts = len(travrs.footprint_sample_points(wpath, WIDTH, LENGTH))
    sel_t, sel_a, sel_w = interleaved_times([typical, authors, worst], repeat=repeat)
    v, va = typical(), authors()
    print(f"\n### Viewpoint selection, L = 150 nodes (640×480 plumb-bob camera, footprint 0.5 m × {WIDTH} m, length {LENGTH} m)\n")
    print_table(
        ["case", "sample points", "nodes tested", "chosen node", "median ms"],
        [
            ["nearest (default), typical", n_pts, "until the first that passes", f"{v.node.index} ({v.distance:.2f} m, {v.visible_fraction:.3f})", ms(sel_t)],
            ["authors (≥ 1 m), typical", n_pts, "until the first that passes", f"{va.node.index} ({va.distance:.2f} m, {va.visible_fraction:.3f})", ms(sel_a)],
            ["worst case: every node fails late", n_wpts, 150, "none", ms(sel_w)],
        ],
    )


def _last(mem: travrs.TrajectoryMemory, n: int) -> travrs.TrajectoryMemory:
    assert len(mem) == n
    return mem


def _offset_for_fraction(cam, T, target: float) -> float:
    """Lateral offset (world +y, the image's left) at which the footprint's visible fraction is ~target."""
    lo, hi = 0.0, 5.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        f = travrs.visible_fraction(cam, T, [[1.5, mid, 0.0], [2.0, mid, 0.0]], WIDTH, LENGTH)
        lo, hi = (mid, hi) if f > target else (lo, mid)
    return lo


def projection(repeat: int) -> None:
    cam = travrs.Camera(K, 640, 480, D)
    T = travrs.world_from_base([0.0, 0.0, 0.0]) @ MOUNT
    dist = np.array(D)
    s = np.linspace(-1.0, 5.0, 30)
    scenarios = [
        # 30 poses from 1 m behind the robot to 5 m ahead, curving.
        ("30 poses, 1 m behind → 5 m ahead", np.column_stack([s, 0.15 * s**2 / 5, 0.06 * s])),
        # Odometry at a low rate: one 6 m segment passing under the camera.
        ("2 poses, 1 m behind → 5 m ahead", np.array([[-1.0, 0.1, 0.05], [5.0, 0.4, 0.05]])),
    ]
    rows = []
    for name, path in scenarios:
        polys = footprint_polygons(path, WIDTH, LENGTH)

        def ours():
            return travrs.project_footprint(cam, T, path, WIDTH, LENGTH)[0]

        def naive():
            """What public code does: project the polygon corners with
            cv2.projectPoints (no clipping, no densification), drop polygons
            with a corner behind the camera, cv2.fillPoly the rest."""
            mask = np.zeros((480, 640), np.uint8)
            R, t = T[:3, :3], T[:3, 3]
            rvec, _ = cv2.Rodrigues(R.T)
            tvec = -R.T @ t
            for p in polys:
                pts = np.column_stack([p, np.zeros(4)])
                if (((pts - t) @ R)[:, 2] <= 0).any():
                    continue
                uv, _ = cv2.projectPoints(pts, rvec, tvec, K, dist)
                cv2.fillPoly(mask, [np.round(uv.reshape(-1, 2)).astype(np.int32)], 1)
            return mask.astype(bool)

        def exact():
            return reference_mask(K, dist, "pinhole", 640, 480, T, polys)[0]

        ref = exact()
        t_ours, t_naive = interleaved_times([ours, naive], repeat=repeat)
        # The exact method is ~1000× slower: timed on its own, so that its
        # OpenCV threads do not disturb the other two.
        t_exact = median_time(exact, repeat=3, warmup=1)
        rows += [
            [name, "travrs.project_footprint", ms(t_ours), 1.0, f"{iou(ours(), ref):.4f}"],
            [name, "corners: cv2.projectPoints + cv2.fillPoly", ms(t_naive), t_naive / t_ours, f"{iou(naive(), ref):.4f}"],
            [name, "exact: cv2.undistortPoints rays ∩ ground", ms(t_exact), t_exact / t_ours, "1 (reference)"],
        ]
    print("\n### project_footprint, 640×480 plumb-bob camera 0.6 m up, pitched 0.45 rad down\n")
    print_table(["path", "method", "median ms", "time / travrs", "IoU vs exact"], rows)


def patch_kernels(repeat: int) -> None:
    rng = np.random.default_rng(0)
    cam = travrs.Camera(K, 640, 480, D)
    T = travrs.world_from_base([0.0, 0.0, 0.0]) @ MOUNT
    mask, _ = travrs.project_footprint(cam, T, [[0.5, 0, 0], [3.0, 0, 0]], 1.0)
    f16 = rng.normal(size=(30, 40, 384)).astype(np.float16)
    f32 = f16.astype(np.float32)
    pm = travrs.patch_mask(mask, (30, 40))
    rows = []
    a, b = interleaved_times([lambda: travrs.patch_mask(mask, (30, 40)), lambda: cv2.resize(mask.astype(np.float32), (40, 30), interpolation=cv2.INTER_AREA) > 0.5], repeat=repeat)
    rows.append(["patch_mask 480×640 → 30×40", ms(a), "cv2.resize INTER_AREA > 0.5", ms(b), b / a])
    a, b = interleaved_times([lambda: travrs.masked_mean(f16, pm), lambda: f16[pm].astype(np.float64).mean(0).astype(np.float32)], repeat=repeat)
    rows.append(["masked_mean 30×40×384 float16", ms(a), "NumPy f[m].astype(f64).mean(0)", ms(b), b / a])
    a, b = interleaved_times([lambda: travrs.masked_mean(f32, pm), lambda: f32[pm].astype(np.float64).mean(0).astype(np.float32)], repeat=repeat)
    rows.append(["masked_mean 30×40×384 float32", ms(a), "NumPy f[m].astype(f64).mean(0)", ms(b), b / a])
    print(f"\n### Patch-grid kernels ({int(pm.sum())} positive patches)\n")
    print_table(["travrs", "median ms", "alternative", "median ms", "alternative / travrs"], rows)


def memory() -> None:
    cam = travrs.Camera(K, 640, 480, D)
    T = MOUNT
    rows = []
    for dtype in ("float16", "float32"):
        mem = travrs.TrajectoryMemory(max_nodes=30, spacing=0.1, dtype=dtype)
        grid = np.zeros((30, 40, 384), np.float32)
        for i in range(30):
            mem.add((0.1 * i, 0.0, 0.0), T, cam, grid, force=True)
        per_map = mem[0].features.nbytes
        rows.append([dtype, f"{per_map:,}", f"{per_map / 1e6:.2f}", f"{mem.nbytes:,}", f"{mem.nbytes / 1e6:.1f}"])
    print("\n### Trajectory memory, L = 30 nodes of a 40×30×384 feature grid (paper: 1.84 MB per map, 55 MB for 30)\n")
    print_table(["dtype", "bytes per map", "MB per map", "nbytes (L = 30)", "MB (L = 30)"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=31)
    args = ap.parse_args()
    print(f"travrs {travrs.__version__}, {travrs.get_num_threads()} threads, OpenCV {cv2.__version__}")
    selection(args.repeat)
    projection(args.repeat)
    patch_kernels(args.repeat)
    memory()


if __name__ == "__main__":
    main()
