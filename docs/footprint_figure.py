"""Draws docs/footprint-conventions.png, the conventions figure of docs/footprint.md.

    .venv/bin/python docs/footprint_figure.py

Four panels: the footprint on the ground seen from above (world and base
frames, swept quadrilaterals, body rectangles, sample lattice), the side view
(camera optical frame, T_world_camera, the ground z = 0), what the camera sees
(the mask from travrs.project_footprint), and the pixel rule on a tiny image
(pixel centres at integers; a pixel is in the mask when its centre is inside).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

import travrs  # noqa: E402

OUT = Path(__file__).resolve().parent / "footprint-conventions.png"
WIDTH, LENGTH = 0.6, 0.5


def arrow(ax, origin, vec, color, label, **kw):
    ax.annotate("", xy=(origin[0] + vec[0], origin[1] + vec[1]), xytext=origin, arrowprops=dict(arrowstyle="->", color=color, lw=2))
    ax.text(origin[0] + 1.12 * vec[0], origin[1] + 1.12 * vec[1], label, color=color, ha="center", va="center", fontsize=10, **kw)


def pixel_rule(ax) -> None:
    """A 12×9 image from a camera looking straight down: the projected
    footprint outline, pixel centres, and the pixels the mask contains."""
    W, H = 12, 9
    cam = travrs.Camera(np.array([[3.0, 0, 5.5], [0, 3.0, 4.0], [0, 0, 1]]), W, H)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([(0, -1, 0), (-1, 0, 0), (0, 0, -1)])  # image right = −y, image down = −x
    T[:3, 3] = (0.0, 0.0, 1.0)
    path = np.array([[0.9, 0.8, -1.75], [-0.3, -0.6, -2.2]])
    mask, _ = travrs.project_footprint(cam, T, path, 1.1)
    ax.imshow(mask, cmap="Greens", vmin=0, vmax=1.6, extent=(-0.5, W - 0.5, H - 0.5, -0.5))
    for k in range(W + 1):
        ax.axvline(k - 0.5, color="0.75", lw=0.8)
    for k in range(H + 1):
        ax.axhline(k - 0.5, color="0.75", lw=0.8)
    v, u = np.mgrid[0:H, 0:W]
    ax.plot(u[mask], v[mask], "o", color="darkgreen", ms=5, label="pixel centre inside: in the mask")
    ax.plot(u[~mask], v[~mask], "o", mfc="none", mec="0.5", ms=5, label="pixel centre outside")
    for poly in travrs.footprint_polygons(path, 1.1):
        ground = np.column_stack([poly, np.zeros(4)])
        cam_pts = (ground - T[:3, 3]) @ T[:3, :3]
        uv = cam.project(cam_pts)
        ax.add_patch(Polygon(uv, closed=True, fc="none", ec="crimson", lw=2, label="projected footprint"))
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(H - 0.5, -0.5)
    ax.set_xticks(range(W))
    ax.set_yticks(range(H))
    ax.set_xlabel("u (pixel centres at integers; image area [−0.5, W − 0.5))")
    ax.set_ylabel("v")
    ax.set_title("The pixel rule (12×9 image, camera looking straight down)")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.9)


def main() -> None:
    # The robot drove from (0, 0) along a gentle left curve; the camera (on the
    # robot at its first pose) looks forward, pitched down.
    s = np.linspace(0.9, 3.4, 6)
    path = np.column_stack([s, 0.12 * (s - 0.9) ** 2, 0.24 * (s - 0.9)])
    mount = travrs.forward_camera_mount(0.7, pitch=0.5, x=0.1)
    T = travrs.world_from_base([0.0, 0.0, 0.0]) @ mount
    K = np.array([[330.0, 0, 319.5], [0, 330.0, 239.5], [0, 0, 1]])
    cam = travrs.Camera(K, 640, 480, [-0.25, 0.06, 0.0, 0.0, 0.0])
    polys = travrs.footprint_polygons(path, WIDTH, LENGTH)
    pts = travrs.footprint_sample_points(path, WIDTH, LENGTH, sample_spacing=0.1)
    mask, frac = travrs.project_footprint(cam, T, path, WIDTH, LENGTH, sample_spacing=0.1)

    fig, axes = plt.subplots(2, 2, figsize=(15, 10.5))
    axes = axes.ravel()

    # --- top view -------------------------------------------------------
    ax = axes[0]
    n_quads = len(path) - 1
    for i, p in enumerate(polys):
        quad = i < n_quads
        ax.add_patch(Polygon(p, closed=True, fc=(0.2, 0.6, 0.3, 0.25) if quad else (0.3, 0.4, 0.9, 0.12),
                             ec="green" if quad else "royalblue", lw=1.2, ls="-" if quad else "--"))
    ax.plot(pts[:, 0], pts[:, 1], ".", color="k", ms=3, label="sample points (lattice, spacing s)")
    ax.plot(path[:, 0], path[:, 1], "o-", color="darkgreen", ms=5, label="path poses (x, y, yaw)")
    for x, y, yaw in path:
        left = np.array([-np.sin(yaw), np.cos(yaw)]) * WIDTH / 2
        ax.plot([x - left[0], x + left[0]], [y - left[1], y + left[1]], color="darkgreen", lw=1)
    i = 3
    ax.text(path[i, 0] - 1.3, path[i, 1] + 0.75, "swept quad [L_i, L_i+1, R_i+1, R_i]\n(L, R: side points ± width/2)", color="green", fontsize=9)
    ax.text(path[-1, 0] - 0.2, path[-1, 1] - 0.75, "body rectangle\n(length × width)", color="royalblue", fontsize=9)
    # world frame
    arrow(ax, (-0.6, -0.9), (0.5, 0), "k", "x_w")
    arrow(ax, (-0.6, -0.9), (0, 0.5), "k", "y_w")
    ax.text(-0.6, -1.05, "world (z up, ground z = 0)", fontsize=8, va="top")
    # base frame at the robot's pose (0, 0, 0), and the camera's view on the ground
    ax.add_patch(Polygon([[0.35, 0.3], [-0.35, 0.3], [-0.35, -0.3], [0.35, -0.3]], closed=True, fc="none", ec="0.3", lw=1.5))
    arrow(ax, (0, 0), (0.45, 0), "crimson", "x_b")
    arrow(ax, (0, 0), (0, 0.45), "crimson", "y_b")
    ax.text(-0.3, -0.45, "robot base, yaw = 0", fontsize=8, color="0.3")
    ax.plot(T[0, 3], T[1, 3], "^", color="purple", ms=9, label="camera centre")
    ax.set_aspect("equal")
    ax.set_xlim(-1.0, 4.2)
    ax.set_ylim(-1.3, 1.9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Top view: the footprint on the ground")
    ax.legend(loc="upper left", fontsize=8)

    # --- side view ------------------------------------------------------
    ax = axes[1]
    ax.axhline(0, color="saddlebrown", lw=2)
    ax.fill_between([-0.6, 4], -0.15, 0, color="burlywood", alpha=0.5)
    ax.text(3.3, -0.1, "ground z = 0", fontsize=9, color="saddlebrown", va="center")
    c = T[:3, 3]
    R = T[:3, :3]
    ax.plot(c[0], c[2], "o", color="purple", ms=8)
    zc, yc = R[:, 2], R[:, 1]
    arrow(ax, (c[0], c[2]), (0.6 * zc[0], 0.6 * zc[2]), "blue", "z_c (forward)")
    arrow(ax, (c[0], c[2]), (0.45 * yc[0], 0.45 * yc[2]), "green", "y_c (down)")
    ax.plot(c[0], c[2], "x", color="red", ms=10, mew=2)
    ax.text(c[0] - 0.35, c[2] + 0.12, "x_c (right) ⊗", color="red", fontsize=9)
    half_v = np.arctan(240 / 330)
    for sgn in (-1, 1):
        ang = -0.5 + sgn * half_v  # pitch 0.5 rad down
        d = np.array([np.cos(ang), np.sin(ang)])
        t = -c[2] / d[1] if d[1] < 0 else 4.0
        end = c[[0, 2]] + min(t, 4.0) * d
        ax.plot([c[0], end[0]], [c[2], end[1]], ":", color="purple")
    ax.plot(path[:, 0], np.zeros(len(path)), "s", color="darkgreen", ms=5)
    ax.text(1.5, 0.12, "footprint (on the ground,\nnot at base height)", color="darkgreen", fontsize=9)
    arrow(ax, (0.0, 0.0), (0.45, 0.0), "crimson", "")
    ax.text(0.03, -0.22, "base origin on the ground", color="crimson", fontsize=8)
    ax.annotate("T_world_camera = world_from_base(pose) @ T_base_camera\np_world = T_world_camera · p_camera",
                xy=(c[0], c[2]), xytext=(0.4, 1.35), fontsize=9, arrowprops=dict(arrowstyle="->", color="0.4"))
    ax.set_aspect("equal")
    ax.set_xlim(-0.6, 4.0)
    ax.set_ylim(-0.3, 1.7)
    ax.set_xlabel("x_w (m)")
    ax.set_ylabel("z_w (m)")
    ax.set_title("Side view: camera optical frame (x right, y down, z forward)")

    # --- image ----------------------------------------------------------
    ax = axes[2]
    ax.imshow(mask, cmap="Greens", vmin=0, vmax=1.6, extent=(-0.5, 639.5, 479.5, -0.5))
    ax.set_title(f"What the camera sees: project_footprint mask (plumb bob k1 = −0.25,\nvisible fraction {frac:.2f}; the notch is the last body rectangle's corner)")
    arrow(ax, (20, 20), (120, 0), "k", "u (column)")
    arrow(ax, (20, 20), (0, 110), "k", "v (row)")
    ax.text(330, 30, "pixel (u, v): centres at integers;\nimage area [−0.5, W−0.5) × [−0.5, H−0.5);\na pixel is in the mask when its\ncentre is inside the projected footprint",
            fontsize=8, va="top")
    ax.set_xlim(-0.5, 639.5)
    ax.set_ylim(479.5, -0.5)
    ax.set_xlabel("u")
    ax.set_ylabel("v")

    pixel_rule(axes[3])
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
