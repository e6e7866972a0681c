"""Synthetic driving sequences with exact answers, for tests and demos.

A robot drives along a winding road over a flat textured ground (the plane
z = 0 of the world frame; conventions of ``docs/footprint.md``). A camera
fixed on the robot (``T_base_camera``) renders each frame by casting one ray
per pixel centre into the scene:

* the **road** — the traversable terrain the robot drives on — a band
  ``|y - c(x)| <= half_width(x)`` around a smooth centreline ``c``; its
  surface turns from one material into another along the way (asphalt into
  gravel by default) so that an online adaptation loop has something to
  adapt to;
* the **verges** — non-traversable grass and rough ground in patches;
* **obstacles** — boxes and vertical cylinders standing on the ground beside
  the road, which occlude parts of it;
* a **far background** — a tree line (a ring wall of varying height around
  the scene) and the sky above it.

All textures are procedural (value noise, fractal sums of octaves, no image
files); octaves finer than a pixel's footprint on the ground are faded out,
a cheap form of mip-mapping that keeps far terrain from aliasing. Rendering
is NumPy only and deterministic given the seed: a 320×240 frame takes about
30 ms here.

Each :class:`Frame` carries the image, the **exact traversable mask** (pixels
whose ray first hits the road, i.e. road not occluded), a label map, the
robot pose ``(x, y, yaw)``, the camera, ``T_world_camera`` and a time stamp.

Lens distortion: the pixel rays come from the camera model (OpenCV plumb-bob
or equidistant fisheye), so distorted sequences are rendered exactly as the
camera would see the scene; pixels with no ray inside the lens's valid field
of view (``travrs.Camera.unproject`` gives NaN) are black and labelled
:data:`INVALID`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _args
from ._core import check_rigid_transform
from .camera import Camera
from .trajectory import forward_camera_mount, world_from_base

__all__ = [
    "Material",
    "Box",
    "Cylinder",
    "Scene",
    "Frame",
    "SyntheticSequence",
    "default_camera",
    "default_mount",
    "default_scene",
    "default_sequence",
    "pixel_rays",
    "with_materials",
    "MATERIALS",
    "INVALID",
    "SKY",
    "BACKGROUND",
    "OBSTACLE",
    "ROAD",
    "GRASS",
    "ROUGH",
    "LABEL_NAMES",
]

# Label map values (Frame.labels).
INVALID, SKY, BACKGROUND, OBSTACLE, ROAD, GRASS, ROUGH = range(7)
LABEL_NAMES = ("invalid", "sky", "background", "obstacle", "road", "grass", "rough")


# --------------------------------------------------------------------------
# Procedural noise
# --------------------------------------------------------------------------

_TABLE_BITS = 8
_TABLE_MASK = (1 << _TABLE_BITS) - 1
_TABLE: Optional[np.ndarray] = None


def _table() -> np.ndarray:
    """The lattice values: a fixed 256×256 table of uniform [-1, 1) values
    (PCG64, fixed seed); row ``k`` of the result holds the values at the four
    corners (x, y), (x+1, y), (x, y+1), (x+1, y+1) of cell ``k = y·256 + x``
    (wrapping), so that one gather fetches a whole cell."""
    global _TABLE
    if _TABLE is None:
        n = 1 << _TABLE_BITS
        v = np.random.default_rng(0x7EA5).uniform(-1.0, 1.0, (n, n)).astype(np.float32)
        v10 = np.roll(v, -1, axis=1)
        v01 = np.roll(v, -1, axis=0)
        v11 = np.roll(v01, -1, axis=1)
        _TABLE = np.ascontiguousarray(np.stack([v, v10, v01, v11], axis=-1).reshape(n * n, 4))
    return _TABLE


def _seed_offset(seed: int) -> Tuple[int, int]:
    h = (seed * 0x9E3779B1 + 0x7F4A7C15) & 0xFFFFFFFF
    h ^= h >> 15
    h = (h * 0x85EBCA6B) & 0xFFFFFFFF
    h ^= h >> 13
    return h & _TABLE_MASK, (h >> _TABLE_BITS) & _TABLE_MASK


def _cell(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """The random values in [-1, 1) at the four corners of lattice cell
    (ix, iy) for ``seed`` (N×4; the lattice repeats every 256 cells, each
    seed reading the table at its own offset)."""
    ox, oy = _seed_offset(seed)
    flat = (((iy + oy) & _TABLE_MASK) << _TABLE_BITS) | ((ix + ox) & _TABLE_MASK)
    return np.take(_table(), flat, axis=0)


def value_noise(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    """Value noise in [-1, 1]: random values on the integer lattice, blended
    with the quintic fade ``6t^5 - 15t^4 + 10t^3`` (continuous slope)."""
    x = np.asarray(x, np.float32)
    y = np.asarray(y, np.float32)
    fx = np.floor(x)
    fy = np.floor(y)
    tx = x - fx
    ty = y - fy
    sx = tx * tx * tx * (tx * (tx * 6 - 15) + 10)
    sy = ty * ty * ty * (ty * (ty * 6 - 15) + 10)
    c = _cell(fx.astype(np.int64), fy.astype(np.int64), seed)
    a = c[..., 0] + sx * (c[..., 1] - c[..., 0])
    b = c[..., 2] + sx * (c[..., 3] - c[..., 2])
    return a + sy * (b - a)


def _octave_weight(freq: float, footprint: Optional[np.ndarray]) -> Union[float, np.ndarray]:
    """Weight of an octave of ``freq`` cycles per metre seen through pixels
    of ``footprint`` metres: 1 below a quarter cycle per pixel, fading to 0
    at half a cycle (the Nyquist limit)."""
    if footprint is None:
        return 1.0
    return np.clip(2.0 - 4.0 * freq * footprint, 0.0, 1.0).astype(np.float32)


def fbm(
    x: np.ndarray,
    y: np.ndarray,
    freq: float,
    octaves: int,
    seed: int,
    footprint: Optional[np.ndarray] = None,
    gain: float = 0.5,
) -> np.ndarray:
    """Fractal sum of ``octaves`` value-noise octaves starting at ``freq``
    cycles per metre (each octave doubles the frequency and multiplies the
    amplitude by ``gain``), normalised so that the total amplitude is 1.
    Octaves too fine for ``footprint`` (metres per pixel) fade to 0, their
    mean."""
    total = np.zeros(np.shape(x), np.float32)
    amp, norm, f = 1.0, 0.0, freq
    for k in range(octaves):
        w = _octave_weight(f, footprint)
        if np.any(w):
            total += (amp * w) * value_noise(x * f, y * f, seed + 7919 * k)
        norm += amp
        amp *= gain
        f *= 2.0
    return total / np.float32(norm)


# --------------------------------------------------------------------------
# Materials
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Material:
    """A procedural ground texture.

    colour = base · (1 + grain · fbm(grain_freq)) + tint · fbm(blotch_freq)
             + speckle_colour · [stones]

    where [stones] marks the cells of a value-noise field at
    ``speckle_freq`` above ``1 - 2·speckle_density`` (small stones or
    aggregate). RGB values are 0–255.
    """

    name: str
    base: Tuple[float, float, float]
    grain: float = 0.2
    grain_freq: float = 8.0
    octaves: int = 4
    tint: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    blotch_freq: float = 0.4
    speckle_colour: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    speckle_freq: float = 20.0
    speckle_density: float = 0.0

    def colour(self, x: np.ndarray, y: np.ndarray, seed: int, footprint: Optional[np.ndarray] = None) -> np.ndarray:
        """The RGB colour (float32, N×3, unclipped) at world points (x, y)."""
        g = fbm(x, y, self.grain_freq, self.octaves, seed, footprint)
        out = np.asarray(self.base, np.float32)[None, :] * (1.0 + self.grain * g)[:, None]
        if any(self.tint):
            b = fbm(x, y, self.blotch_freq, 2, seed + 101)
            out += np.asarray(self.tint, np.float32)[None, :] * b[:, None]
        if self.speckle_density > 0.0:
            n = value_noise(x * self.speckle_freq, y * self.speckle_freq, seed + 211)
            stones = (n > 1.0 - 2.0 * self.speckle_density).astype(np.float32)
            w = _octave_weight(self.speckle_freq, footprint)
            # Faded: the stones' mean contribution instead of the stones.
            s = w * stones + (1.0 - w) * np.float32(self.speckle_density * 0.5)
            out += np.asarray(self.speckle_colour, np.float32)[None, :] * s[:, None]
        return out


MATERIALS: Dict[str, Material] = {
    "asphalt": Material(
        "asphalt", (78, 78, 82), grain=0.22, grain_freq=10.0, octaves=4, tint=(6, 6, 6),
        speckle_colour=(70, 70, 65), speckle_freq=40.0, speckle_density=0.06,
    ),
    "gravel": Material(
        "gravel", (168, 150, 122), grain=0.30, grain_freq=14.0, octaves=4, tint=(10, 8, 4),
        speckle_colour=(-70, -65, -55), speckle_freq=22.0, speckle_density=0.18,
    ),
    "grass": Material(
        "grass", (66, 118, 44), grain=0.35, grain_freq=12.0, octaves=4, tint=(30, 20, -6),
        blotch_freq=0.3,
    ),
    "rough": Material(
        "rough", (118, 92, 66), grain=0.35, grain_freq=6.0, octaves=5, tint=(12, 10, 6),
        speckle_colour=(-45, -40, -35), speckle_freq=9.0, speckle_density=0.15,
    ),
    "treeline": Material("treeline", (42, 72, 38), grain=0.45, grain_freq=1.5, octaves=4, tint=(10, 12, 4)),
}


# --------------------------------------------------------------------------
# Obstacles
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Box:
    """A box standing on the ground: centre (x, y), size (sx along its yaw
    direction, sy across), height, yaw (rad), RGB colour."""

    x: float
    y: float
    sx: float
    sy: float
    height: float
    yaw: float = 0.0
    colour: Tuple[float, float, float] = (150, 110, 70)

    def bounding_sphere(self) -> Tuple[np.ndarray, float]:
        """Centre and radius of a sphere enclosing the box (a cheap ray test before the exact one)."""
        h = 0.5 * self.height
        return np.array([self.x, self.y, h]), 0.5 * math.sqrt(self.sx ** 2 + self.sy ** 2 + self.height ** 2)

    def intersect(self, o: np.ndarray, d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Ray parameter of the first hit (inf where missed) and the world
        normal there, for rays o + t·d (slab method)."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        # World → box frame: rotate by -yaw about z around the centre.
        ox, oy = o[0] - self.x, o[1] - self.y
        lo = np.array([c * ox + s * oy, -s * ox + c * oy, o[2]])
        ld = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
        lo_b = np.array([-self.sx / 2, -self.sy / 2, 0.0])
        hi_b = np.array([self.sx / 2, self.sy / 2, self.height])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / ld
            t1 = (lo_b[None, :] - lo[None, :]) * inv
            t2 = (hi_b[None, :] - lo[None, :]) * inv
        tmin = np.nan_to_num(np.minimum(t1, t2), nan=-np.inf)
        tmax = np.nan_to_num(np.maximum(t1, t2), nan=np.inf)
        axis = np.argmax(tmin, axis=1)
        tn = tmin[np.arange(len(d)), axis]
        tf = np.min(tmax, axis=1)
        hit = (tn <= tf) & (tn > 1e-6)
        t = np.where(hit, tn, np.inf)
        sign = -np.sign(ld[np.arange(len(d)), axis])
        nl = np.zeros_like(ld)
        nl[np.arange(len(d)), axis] = sign
        normal = np.stack([c * nl[:, 0] - s * nl[:, 1], s * nl[:, 0] + c * nl[:, 1], nl[:, 2]], axis=1)
        return t, normal


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the ground: axis at (x, y), radius,
    height, RGB colour."""

    x: float
    y: float
    radius: float
    height: float
    colour: Tuple[float, float, float] = (170, 55, 40)

    def bounding_sphere(self) -> Tuple[np.ndarray, float]:
        """Centre and radius of a sphere enclosing the cylinder (a cheap ray test before the exact one)."""
        return np.array([self.x, self.y, 0.5 * self.height]), math.sqrt(self.radius ** 2 + 0.25 * self.height ** 2)

    def intersect(self, o: np.ndarray, d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Ray parameter of the first hit (inf where missed) and the world
        normal there: the side (quadratic in x, y) or the top cap."""
        ox, oy = o[0] - self.x, o[1] - self.y
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2.0 * (ox * d[:, 0] + oy * d[:, 1])
        cc = ox * ox + oy * oy - self.radius ** 2
        disc = b * b - 4.0 * a * cc
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
            zs = o[2] + ts * d[:, 2]
            side = (disc > 0) & (a > 1e-12) & (ts > 1e-6) & (zs >= 0.0) & (zs <= self.height)
            tc = (self.height - o[2]) / d[:, 2]
            xc = ox + tc * d[:, 0]
            yc = oy + tc * d[:, 1]
            cap = (tc > 1e-6) & (xc * xc + yc * yc <= self.radius ** 2)
        t_side = np.where(side, ts, np.inf)
        t_cap = np.where(cap, tc, np.inf)
        t = np.minimum(t_side, t_cap)
        n_side = np.stack([ox + ts * d[:, 0], oy + ts * d[:, 1], np.zeros_like(ts)], axis=1) / self.radius
        n_cap = np.zeros_like(n_side)
        n_cap[:, 2] = 1.0
        normal = np.where((t_cap < t_side)[:, None], n_cap, n_side)
        return t, np.nan_to_num(normal)


# --------------------------------------------------------------------------
# Camera and mount
# --------------------------------------------------------------------------


def default_camera(width: int = 320, height: int = 240, hfov_deg: float = 70.0,
                   distortion: Optional[Sequence[float]] = None, model: str = "pinhole") -> Camera:
    """A :class:`travrs.Camera` of the given horizontal field of view
    (measured without distortion: ``f = (W/2) / tan(hfov/2)`` for the pinhole
    model, ``f = (W/2) / (hfov/2)`` for the equidistant fisheye), square
    pixels and the principal point at the image centre."""
    width = _args.integer("width", width, 1)
    height = _args.integer("height", height, 1)
    hfov_deg = _args.real("hfov_deg", hfov_deg, lo=0.0, lo_open=True,
                          hi=(360.0 if model == "fisheye" else 180.0), hi_open=True)
    half = math.radians(hfov_deg) / 2.0
    f = (width / 2.0) / (half if model == "fisheye" else math.tan(half))
    K = [[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]]
    d = None if not distortion else np.asarray(distortion, np.float64)
    return Camera(K, int(width), int(height), d, model)


def default_mount() -> np.ndarray:
    """The sequences' ``T_base_camera``: 0.8 m up, 0.2 m forward, looking
    along the heading, pitched 20° down (:func:`travrs.forward_camera_mount`)."""
    return forward_camera_mount(0.8, math.radians(20.0), x=0.2)


def pixel_rays(camera: Camera) -> Tuple[np.ndarray, np.ndarray]:
    """Unit ray directions in the camera frame through every pixel centre,
    row-major (H·W×3, from ``camera.unproject``), and whether each pixel has
    a ray inside the lens's valid field of view (H·W,)."""
    w, h = camera.width, camera.height
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.asarray(camera.unproject(np.stack([uu.ravel(), vv.ravel()], axis=1)), np.float64)
    valid = np.all(np.isfinite(rays), axis=1)
    rays = np.where(valid[:, None], rays, np.array([0.0, 0.0, 1.0]))
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    return rays, valid


def _as_camera(camera: object) -> Camera:
    if isinstance(camera, Camera):
        return camera
    raise TypeError(f"camera: expected a travrs.Camera, got {type(camera).__name__}")


# --------------------------------------------------------------------------
# The scene
# --------------------------------------------------------------------------


_CHUNK = 16384  # rays shaded at a time


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass
class Scene:
    """The world of a synthetic sequence.

    The road's centreline is ``c(x) = Σ a_i sin(2π x / P_i + φ_i)`` over
    ``curves = ((a_i, P_i, φ_i), ...)``; the road is the band
    ``|y - c(x)| <= half_width(x)``, ``half_width(x) = road_half_width
    · (1 + width_variation · noise(x / 4 m))``. Its material blends from
    ``road_materials[0]`` to ``road_materials[1]`` between
    ``transition[0]`` and ``transition[1]`` (metres along x), the blend
    boundary itself perturbed by noise so that the change is patchy. Off the
    road, a low-frequency noise field picks ``grass`` or ``rough`` ground.
    The tree line is a ring wall of radius ``wall_radius`` around
    ``wall_centre``.
    """

    seed: int = 0
    curves: Tuple[Tuple[float, float, float], ...] = ((1.5, 30.0, 0.0), (0.5, 11.0, 1.0))
    road_half_width: float = 1.4
    width_variation: float = 0.1
    road_materials: Tuple[str, str] = ("asphalt", "gravel")
    transition: Tuple[float, float] = (14.0, 17.0)
    verge_materials: Tuple[str, str] = ("grass", "rough")
    rough_fraction: float = 0.4
    materials: Dict[str, Material] = field(default_factory=lambda: dict(MATERIALS))
    obstacles: List[Union[Box, Cylinder]] = field(default_factory=list)
    wall_centre: Tuple[float, float] = (15.0, 0.0)
    wall_radius: float = 40.0
    wall_height: float = 4.0
    sun: Tuple[float, float, float] = (0.4, 0.3, 0.85)

    # -- the road ---------------------------------------------------------

    def centreline(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``c(x)`` and its slope ``c'(x)``."""
        x = np.asarray(x, np.float64)
        y = np.zeros_like(x)
        dy = np.zeros_like(x)
        for a, p, phi in self.curves:
            w = 2.0 * math.pi / p
            y += a * np.sin(w * x + phi)
            dy += a * w * np.cos(w * x + phi)
        return y, dy

    def half_width(self, x: np.ndarray) -> np.ndarray:
        """The road's half-width (metres, measured along y) at ``x``."""
        x = np.asarray(x, np.float64)
        n = value_noise(x / 4.0, np.zeros_like(x), self.seed + 31)
        return self.road_half_width * (1.0 + self.width_variation * n)

    def is_road(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """True for ground points (x, y) on the road."""
        c, _ = self.centreline(x)
        return np.abs(np.asarray(y) - c) <= self.half_width(x)

    def road_blend(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Share (0–1) of the second road material at ground points."""
        a, b = self.transition
        jitter = 0.35 * (b - a) * fbm(x, y, 0.5, 3, self.seed + 53)
        return _smoothstep((np.asarray(x) + jitter - a) / max(b - a, 1e-9))

    def path(self, start: float = 0.0, distance: float = 30.0, step: float = 0.1,
             offset: float = 0.0, weave: float = 0.0) -> np.ndarray:
        """``floor(distance / step) + 1`` poses ``(x, y, yaw)`` along the curve
        at lateral ``offset + weave · sin(2π (x − start) / 7 m)`` from the
        centreline, starting at x = ``start``, each exactly ``step`` metres
        (straight-line distance, the distance the trajectory memory and the
        adapter measure) from the previous one; yaw along the curve's
        tangent."""
        if not (step > 0 and distance >= 0):
            raise ValueError(f"step, distance: expected step > 0 and distance >= 0, got {step}, {distance}")
        xs = np.linspace(start, start + distance * 1.2 + 1.0, int((distance * 1.2 + 1.0) / 0.005) + 2)
        c, dc = self.centreline(xs)
        lat = offset + weave * np.sin(2.0 * math.pi * (xs - start) / 7.0)
        nrm = np.sqrt(1.0 + dc * dc)
        P = np.stack([xs - lat * dc / nrm, c + lat / nrm], axis=1)  # dense polyline, 5 mm apart in x
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(P, axis=0).T))])
        tx = np.gradient(P[:, 0], s)
        ty = np.gradient(P[:, 1], s)
        n = int(math.floor(distance / step + 1e-9)) + 1
        out = np.zeros((n, 3))
        cur, k, t = P[0].copy(), 0, 0.0  # position, segment P[k] → P[k+1], parameter on it
        for i in range(n):
            if i > 0:
                # The first point of the polyline beyond cur at distance `step`:
                # walk segments until the far end is at least `step` away, then
                # solve |a + u (b − a) − cur| = step on that segment.
                while np.hypot(*(P[k + 1] - cur)) < step:
                    k, t = k + 1, 0.0
                a, b = P[k] + t * (P[k + 1] - P[k]), P[k + 1]
                d, e = b - a, a - cur
                qa, qb, qc = d @ d, 2.0 * (d @ e), e @ e - step * step
                u = (-qb + math.sqrt(max(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
                t = t + u * (1.0 - t)
                cur = P[k] + t * (P[k + 1] - P[k])
            sk = s[k] + t * (s[k + 1] - s[k])
            out[i] = cur[0], cur[1], math.atan2(np.interp(sk, s, ty), np.interp(sk, s, tx))
        return out

    # -- rendering --------------------------------------------------------

    def _ground(self, x: np.ndarray, y: np.ndarray, footprint: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Colours (N×3 float) and labels of ground points."""
        n = len(x)
        col = np.zeros((n, 3), np.float32)
        lab = np.full(n, GRASS, np.uint8)
        road = self.is_road(x, y)
        if road.any():
            xr, yr, fr = x[road], y[road], footprint[road]
            beta = self.road_blend(xr, yr)
            m0, m1 = (self.materials[m] for m in self.road_materials)
            rc = np.zeros((len(xr), 3), np.float32)
            lo, hi = beta < 1.0, beta > 0.0
            if lo.any():
                rc[lo] += (1.0 - beta[lo])[:, None] * m0.colour(xr[lo], yr[lo], self.seed + 1, fr[lo])
            if hi.any():
                rc[hi] += beta[hi][:, None] * m1.colour(xr[hi], yr[hi], self.seed + 2, fr[hi])
            col[road] = rc
            lab[road] = ROAD
        off = ~road
        if off.any():
            xo, yo, fo = x[off], y[off], footprint[off]
            sel = fbm(xo, yo, 0.15, 3, self.seed + 71) > (1.0 - 2.0 * self.rough_fraction) * 0.5
            g, r = (self.materials[m] for m in self.verge_materials)
            oc = np.zeros((len(xo), 3), np.float32)
            if (~sel).any():
                oc[~sel] = g.colour(xo[~sel], yo[~sel], self.seed + 3, fo[~sel])
            if sel.any():
                oc[sel] = r.colour(xo[sel], yo[sel], self.seed + 4, fo[sel])
            col[off] = oc
            lab[off] = np.where(sel, ROUGH, GRASS)
        return col, lab

    def _wall(self, o: np.ndarray, d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Ray parameter of the tree line (inf above it) and the angle
        coordinate of the hit."""
        cx, cy = self.wall_centre
        ox, oy = o[0] - cx, o[1] - cy
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = 2.0 * (ox * d[:, 0] + oy * d[:, 1])
        c = ox * ox + oy * oy - self.wall_radius ** 2
        disc = np.maximum(b * b - 4.0 * a * c, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (-b + np.sqrt(disc)) / (2.0 * a)
        t = np.where(a > 1e-12, t, np.inf)
        hx, hy = ox + t * d[:, 0], oy + t * d[:, 1]
        theta = np.arctan2(hy, hx)
        arc = np.nan_to_num(theta * self.wall_radius)
        top = self.wall_height * (0.6 + 0.4 * fbm(arc, np.zeros_like(arc), 0.15, 4, self.seed + 91))
        z = o[2] + t * d[:, 2]
        t = np.where((t > 0) & (z <= top), t, np.inf)
        return t, arc

    def render(self, camera: Camera, T_world_camera: np.ndarray,
               rays: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Renders one view: ``(image, labels, depth)``.

        image: H×W×3 uint8 RGB; labels: H×W uint8 (:data:`ROAD`,
        :data:`GRASS`, …); depth: H×W float32, the distance along each
        pixel's ray to the first surface (inf for the sky, nan for invalid
        pixels). ``rays`` are :func:`pixel_rays` of the camera, passed to skip
        recomputing them.
        """
        spec = _as_camera(camera)
        rc, valid = rays if rays is not None else pixel_rays(spec)
        T = np.asarray(T_world_camera, np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"T_world_camera: expected a finite 4×4 matrix, got {T.shape}")
        f = float(spec.K[0, 0])
        n = len(rc)
        img = np.zeros((n, 3), np.float32)
        lab = np.zeros(n, np.uint8)
        depth = np.zeros(n, np.float32)
        # Chunks of rows keep the working arrays in cache.
        step = max(1, _CHUNK // spec.width) * spec.width
        for a in range(0, n, step):
            b = min(n, a + step)
            img[a:b], lab[a:b], depth[a:b] = self._shade(T, rc[a:b] @ T[:3, :3].T, f)
        img[~valid] = 0.0
        lab[~valid] = INVALID
        depth[~valid] = np.nan
        image = np.clip(np.rint(img), 0, 255).astype(np.uint8).reshape(spec.height, spec.width, 3)
        return image, lab.reshape(spec.height, spec.width), depth.reshape(spec.height, spec.width)

    def _shade(self, T: np.ndarray, d: np.ndarray, f: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Colour, label and depth of world rays ``T[:3, 3] + t·d``, for a
        camera of focal length ``f`` pixels."""
        o = T[:3, 3]
        n = len(d)
        # Candidates: ground, wall, obstacles.
        with np.errstate(divide="ignore", invalid="ignore"):
            t_ground = np.where(d[:, 2] < -1e-9, -o[2] / d[:, 2], np.inf)
        # The wall is tested only on rays that do not reach the ground well
        # inside it (the ring's radius minus the camera's offset from its centre).
        inside = self.wall_radius - math.hypot(o[0] - self.wall_centre[0], o[1] - self.wall_centre[1])
        far = np.flatnonzero(~(t_ground * np.hypot(d[:, 0], d[:, 1]) < inside))
        t_wall = np.full(n, np.inf)
        arc = np.zeros(n)
        if far.size:
            t_wall[far], arc[far] = self._wall(o, d[far])
        t_best = np.minimum(t_ground, t_wall)
        obst = np.full(n, -1, np.int32)
        normal = np.zeros((n, 3))
        for i, ob in enumerate(self.obstacles):
            # Cull with the bounding sphere, then intersect the rays left.
            c, r = ob.bounding_sphere()
            oc = c - o
            tca = d @ oc
            near = (tca * tca >= oc @ oc - r * r) & (tca + r > 0.0)
            idx = np.flatnonzero(near)
            if idx.size == 0:
                continue
            t_o, n_o = ob.intersect(o, d[idx])
            closer = t_o < t_best[idx]
            if closer.any():
                j = idx[closer]
                t_best[j] = t_o[closer]
                obst[j] = i
                normal[j] = n_o[closer]
        is_obst = obst >= 0
        is_ground = ~is_obst & (t_ground <= t_wall) & np.isfinite(t_ground)
        is_wall = ~is_obst & ~is_ground & np.isfinite(t_wall)
        is_sky = ~(is_obst | is_ground | is_wall)

        img = np.zeros((n, 3), np.float32)
        lab = np.full(n, SKY, np.uint8)
        if is_ground.any():
            tg = t_ground[is_ground]
            hit = o[None, :] + tg[:, None] * d[is_ground]
            # Pixel footprint on the ground: geometric mean of its two sides.
            fp = tg / f / np.sqrt(np.maximum(np.abs(d[is_ground, 2]), 0.02))
            col, gl = self._ground(hit[:, 0], hit[:, 1], fp)
            img[is_ground] = col
            lab[is_ground] = gl
        if is_wall.any():
            tw = t_wall[is_wall]
            z = o[2] + tw * d[is_wall, 2]
            fp = tw / f
            col = self.materials["treeline"].colour(arc[is_wall], z, self.seed + 5, fp)
            img[is_wall] = col * (0.75 + 0.25 * np.clip(z / self.wall_height, 0, 1))[:, None]
            lab[is_wall] = BACKGROUND
        if is_obst.any():
            sun = np.asarray(self.sun, np.float64)
            sun /= np.linalg.norm(sun)
            shade = 0.45 + 0.55 * np.clip(normal[is_obst] @ sun, 0.0, 1.0)
            hit = o[None, :] + t_best[is_obst, None] * d[is_obst]
            grain = 1.0 + 0.08 * value_noise(hit[:, 0] * 20 + hit[:, 2] * 13, hit[:, 1] * 20 - hit[:, 2] * 7,
                                             self.seed + 6)
            base = np.array([self.obstacles[i].colour for i in range(len(self.obstacles))], np.float32)
            img[is_obst] = base[obst[is_obst]] * (shade * grain)[:, None]
            lab[is_obst] = OBSTACLE
        if is_sky.any():
            elev = np.clip(d[is_sky, 2], 0.0, 1.0)
            horizon = np.array([190, 210, 235], np.float32)
            zenith = np.array([80, 130, 210], np.float32)
            img[is_sky] = horizon + (zenith - horizon) * np.sqrt(elev)[:, None]
        return img, lab, np.where(is_sky, np.inf, t_best).astype(np.float32)

    def ground_patch(self, x: float, y: float, size: float = 1.0, pixels: int = 64) -> np.ndarray:
        """A top-down orthographic view (``pixels``×``pixels`` uint8 RGB) of
        the ground square of side ``size`` metres centred on (x, y) — a
        "reference image" of the terrain there. Image up is +x (forward)."""
        s = (np.arange(pixels) + 0.5) / pixels * size - size / 2.0
        gy, gx = np.meshgrid(-s, -s)  # rows: x decreasing downwards; columns: y decreasing rightwards
        px = (x + gx).ravel()
        py = (y + gy).ravel()
        col, _ = self._ground(px, py, np.full(px.shape, size / pixels))
        return np.clip(np.rint(col), 0, 255).astype(np.uint8).reshape(pixels, pixels, 3)


def default_scene(seed: int = 0, n_obstacles: int = 14, length: float = 32.0, **kwargs: object) -> Scene:
    """The built-in scene: a winding road asphalt → gravel over
    ``transition`` (default 14–17 m), grass and rough verges, ``n_obstacles``
    boxes and cylinders placed beside the road (partly overlapping its edge
    but clear of the robot's lane: a centre at |lateral| >= 0.9 m plus half
    the obstacle's length, which keeps it outside the robot's 0.5 m), a tree
    line and sky.
    Obstacle placement depends only on ``seed``."""
    seed = _args.integer("seed", seed, 0)
    n_obstacles = _args.integer("n_obstacles", n_obstacles, 0)
    # Obstacles are placed from 2 m on, and the road needs some length.
    length = _args.real("length", length, lo=2.0, hi=1e6)
    kwargs.setdefault("wall_centre", (length / 2.0, 0.0))
    kwargs.setdefault("wall_radius", length / 2.0 + 25.0)
    scene = Scene(seed=seed, **kwargs)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    colours = [(150, 110, 70), (145, 145, 140), (170, 55, 40), (50, 80, 160), (200, 160, 40)]
    obstacles: List[Union[Box, Cylinder]] = []
    xs = np.sort(rng.uniform(2.0, length, n_obstacles))
    for x in xs:
        c, _ = scene.centreline(np.array([x]))
        side = rng.choice([-1.0, 1.0])
        hw = float(scene.half_width(np.array([x]))[0])
        lateral = side * (hw + rng.uniform(-0.4, 1.5))
        col = colours[int(rng.integers(len(colours)))]
        if rng.random() < 0.5:
            size = rng.uniform(0.3, 0.8)
            lateral = side * max(abs(lateral), 0.9 + size / 2)
            obstacles.append(Box(float(x), float(c[0] + lateral), size, rng.uniform(0.3, 0.8),
                                 rng.uniform(0.3, 1.2), rng.uniform(0, math.pi), col))
        else:
            r = rng.uniform(0.15, 0.35)
            lateral = side * max(abs(lateral), 0.9 + r)
            obstacles.append(Cylinder(float(x), float(c[0] + lateral), r, rng.uniform(0.4, 1.3), col))
    scene.obstacles = obstacles
    return scene


# --------------------------------------------------------------------------
# Sequences
# --------------------------------------------------------------------------


@dataclass
class Frame:
    """One rendered frame with its exact answers.

    Attributes:
        index: frame number in the sequence.
        stamp: time stamp, seconds.
        image: H×W×3 uint8 RGB.
        mask: H×W bool, the exact traversable mask: pixels whose ray first
            hits the road (road not occluded by an obstacle).
        labels: H×W uint8 label map (:data:`LABEL_NAMES`).
        depth: H×W float32 distance along the ray (inf: sky, nan: invalid).
        pose: (3,) robot base pose ``(x, y, yaw)`` in the world frame.
        camera: the :class:`travrs.Camera`.
        T_world_camera: 4×4, camera → world.
    """

    index: int
    stamp: float
    image: np.ndarray
    mask: np.ndarray
    labels: np.ndarray
    depth: np.ndarray
    pose: np.ndarray
    camera: Camera
    T_world_camera: np.ndarray


class SyntheticSequence:
    """A robot driving through a :class:`Scene`, rendered lazily.

    ``seq[i]`` renders frame ``i`` (deterministic); ``len(seq)``, iteration
    and slicing (``seq[a:b]`` gives a list) work as for a list. ``poses``
    (N×3), ``stamps`` (N,), ``camera`` and ``T_base_camera`` are available
    without rendering.
    """

    def __init__(self, scene: Scene, poses: np.ndarray, camera: Camera, T_base_camera: np.ndarray,
                 stamps: Optional[np.ndarray] = None, start_stamp: float = 1000.0, fps: float = 10.0):
        poses = np.asarray(poses, np.float64)
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise ValueError(f"poses: expected an N×3 array of (x, y, yaw), got shape {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("poses: expected finite values, got NaN or infinity")
        T = check_rigid_transform(T_base_camera, "T_base_camera")
        self.scene = scene
        self.poses = poses
        self.camera = _as_camera(camera)
        self.T_base_camera = T
        if stamps is None:
            stamps = start_stamp + np.arange(len(poses)) / fps
        self.stamps = np.asarray(stamps, np.float64)
        if self.stamps.shape != (len(poses),):
            raise ValueError(f"stamps: expected shape ({len(poses)},), got {self.stamps.shape}")
        if not np.all(np.isfinite(self.stamps)):
            raise ValueError("stamps: expected finite times (check fps and start_stamp), got NaN or infinity")
        self._rays: Optional[Tuple[np.ndarray, np.ndarray]] = None

    def __len__(self) -> int:
        return len(self.poses)

    def T_world_camera(self, i: int) -> np.ndarray:
        """``world_from_base(pose_i) · T_base_camera``."""
        return world_from_base(self.poses[i]) @ self.T_base_camera

    def __getitem__(self, i: Union[int, slice]) -> Union[Frame, List[Frame]]:  # type: ignore[override]
        if isinstance(i, slice):
            return [self._frame(k) for k in range(*i.indices(len(self)))]
        k = int(i)
        if k < 0:
            k += len(self)
        if not 0 <= k < len(self):
            raise IndexError(f"frame index {i} out of range for a sequence of {len(self)}")
        return self._frame(k)

    def __iter__(self) -> Iterator[Frame]:
        for k in range(len(self)):
            yield self._frame(k)

    def _frame(self, k: int) -> Frame:
        if self._rays is None:
            self._rays = pixel_rays(self.camera)
        T = self.T_world_camera(k)
        image, labels, depth = self.scene.render(self.camera, T, self._rays)
        return Frame(k, float(self.stamps[k]), image, labels == ROAD, labels, depth, self.poses[k].copy(),
                     self.camera, T)

    def reference_image(self, pixels: int = 64, size: float = 1.0, at: int = 0) -> np.ndarray:
        """A top-down patch of the road surface under pose ``at`` (see
        :meth:`Scene.ground_patch`): the reference image of the terrain the
        robot starts on."""
        pixels = _args.integer("pixels", pixels, 1, 4096)
        size = _args.positive("size", size)
        x, y, _ = self.poses[at]
        return self.scene.ground_patch(float(x), float(y), size, pixels)


def default_sequence(
    n_frames: int = 200,
    width: int = 320,
    height: int = 240,
    step: float = 0.1,
    seed: int = 0,
    distortion: Optional[Sequence[float]] = None,
    model: str = "pinhole",
    hfov_deg: float = 70.0,
    T_base_camera: Optional[np.ndarray] = None,
    fps: float = 10.0,
    weave: float = 0.25,
    scene: Optional[Scene] = None,
) -> SyntheticSequence:
    """The built-in sequence: :func:`default_scene` driven from x = 0 for
    ``n_frames`` frames, one every ``step`` metres (``fps`` frames per
    second, so speed = step · fps), weaving ``weave`` metres about the
    centreline. Camera: ``hfov_deg`` horizontal field of view, optional
    distortion (``model`` "pinhole" with plumb-bob k1 k2 p1 p2 [k3], or
    "fisheye" with k1..k4; :func:`default_camera`), mounted by
    :func:`default_mount` (0.8 m up, 0.2 m forward, 20° down) unless
    ``T_base_camera`` is given.

    With the defaults (200 frames, 0.1 m) the robot covers 19.9 m: the road
    turns from asphalt to gravel between 14 and 17 m, so the change is in
    view from about frame 100.
    """
    n_frames = _args.integer("n_frames", n_frames, 1)
    step = _args.positive("step", step)
    fps = _args.positive("fps", fps)
    weave = _args.real("weave", weave)
    sc = scene if scene is not None else default_scene(seed, length=(n_frames - 1) * step + 12.0)
    poses = sc.path(0.0, (n_frames - 1) * step, step, weave=weave)[:n_frames]
    if model not in ("pinhole", "fisheye"):
        raise ValueError(f"model: expected 'pinhole' or 'fisheye', got {model!r}")
    cam = default_camera(width, height, hfov_deg, distortion, model)
    Tbc = default_mount() if T_base_camera is None else np.asarray(T_base_camera, np.float64)
    return SyntheticSequence(sc, poses, cam, Tbc, fps=fps)


def with_materials(scene: Scene, **changes: Material) -> Scene:
    """A copy of ``scene`` with some materials replaced (by name)."""
    mats = dict(scene.materials)
    mats.update(changes)
    return replace(scene, materials=mats)
