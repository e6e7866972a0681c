"""Trajectory memory and the choice of a past view (TARTS §3.5.1).

The robot keeps the last ``L`` views it passed, one every ``d`` metres: a
FIFO of nodes, each holding the base pose, the camera pose and intrinsics,
and the patch feature grid of the image taken there. When an update is due,
the footprint of the recently driven path is projected into the best past
view (:meth:`TrajectoryMemory.select_viewpoint`), whose features then feed
the prototype (``patch_mask`` + ``masked_mean``).

Geometry conventions (``docs/footprint.md``): world frame z up, ground
z = 0; base pose ``(x, y, yaw)``, yaw about +z, 0 = facing +x; camera
optical frame x right, y down, z forward; ``T_world_camera`` maps camera to
world coordinates, ``T_world_camera = world_from_base(pose) @ T_base_camera``.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass
from typing import Deque, Iterator, NamedTuple, Optional, Tuple, Union

import numpy as np

from . import _args, _core
from ._locking import Locked

__all__ = ["DEFAULT_RHO", "AUTHORS_MIN_DISTANCE", "RULES", "world_from_base", "forward_camera_mount", "TrajectoryNode",
           "Viewpoint", "TrajectoryMemory"]

DTypeLike = Union[str, type, np.dtype]

#: The paper's visibility threshold ρ_proj.
DEFAULT_RHO = 0.95
#: The authors' code: candidate views at least this far (m) from the footprint centre.
AUTHORS_MIN_DISTANCE = 1.0
RULES = ("nearest", "authors")


def world_from_base(pose) -> np.ndarray:
    """``T_world_base`` of a base pose ``(x, y, yaw)``: 4×4, base x forward,
    y left, z up, origin on the ground (z = 0)."""
    x, y, yaw = _pose(pose)
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def forward_camera_mount(height: float, pitch: float = 0.0, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    """``T_base_camera`` of a camera looking forward: optical axis along base
    +x, tilted down by ``pitch`` radians (positive = towards the ground), then
    turned by ``yaw`` about base +z, its centre at ``(x, y, height)`` in the
    base frame. At ``pitch = yaw = 0`` the rotation's columns (camera x, y, z
    in base coordinates) are ``(0, −1, 0), (0, 0, −1), (1, 0, 0)``.

    Raises:
        TypeError, ValueError: an argument that is not a finite number.
    """
    height, pitch, x, y, yaw = (_args.real(n, v) for n, v in
                                (("height", height), ("pitch", pitch), ("x", x), ("y", y), ("yaw", yaw)))
    cp, sp = math.cos(pitch), math.sin(pitch)
    level = np.array([[0.0, -sp, cp], [-1.0, 0.0, 0.0], [0.0, -cp, -sp]])
    cy, sy = math.cos(yaw), math.sin(yaw)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = rz @ level
    T[:3, 3] = (x, y, height)
    return T


@dataclass(frozen=True)
class TrajectoryNode:
    """One node N_i of the trajectory memory (TARTS §3.5.1).

    Attributes:
        index: position in the sequence of all nodes ever added (0, 1, 2, …;
            never reused), the paper's timestep i.
        timestamp: the caller's time stamp, or None.
        pose: base pose ``(x, y, yaw)``, float64 (3,).
        T_world_camera: camera → world, float64 4×4.
        camera: the intrinsics of the image.
        features: the image's patch feature grid, h×w×D, read-only, in the
            memory's dtype.
    """

    index: int
    timestamp: Optional[float]
    pose: np.ndarray
    T_world_camera: np.ndarray
    camera: _core.Camera
    features: np.ndarray

    @property
    def nbytes(self) -> int:
        """Bytes held by the node's arrays."""
        return int(self.features.nbytes + self.pose.nbytes + self.T_world_camera.nbytes)


class Viewpoint(NamedTuple):
    """The view chosen by :meth:`TrajectoryMemory.select_viewpoint`."""

    node: TrajectoryNode
    visible_fraction: float
    distance: float


class TrajectoryMemory(Locked):
    """FIFO of the last ``max_nodes`` views, one every ``spacing`` metres
    (TARTS §3.5.1 defines L and d; §4.2 sets L = 30 nodes, d = 0.1 m).

    Args:
        max_nodes: L, ≥ 1; the oldest node is dropped when a new one exceeds it.
        spacing: d, metres ≥ 0: a node is added when the base has moved at
            least this far (straight-line distance on the ground) from the
            last node's position (to within 1 µm, see ``should_add``).
        dtype: storage type of the feature grids, ``"float16"`` (half the
            memory; features are unit-scale, float16 keeps ~3 significant
            digits) or ``"float32"``.

    Memory: a 40×30×384 grid takes 0.92 MB in float16 and 1.84 MB in float32
    (the paper's figure), so L = 30 nodes hold 27.6 MB or 55.3 MB; ``nbytes``
    reports the exact total.

    Threads: a memory may be shared, e.g. filled by a camera callback while
    another thread chooses views. Each ``add`` and ``clear`` is atomic (the
    spacing and the indices hold as for calls in a row), and reading it
    (iteration, ``nodes``, ``nbytes``, ``select_viewpoint``) sees it before
    or after each change.
    """

    def __init__(self, max_nodes: int = 30, spacing: float = 0.1, dtype: DTypeLike = "float16") -> None:
        if isinstance(max_nodes, bool) or not isinstance(max_nodes, (int, np.integer)) or max_nodes < 1:
            raise ValueError(f"max_nodes: expected an integer ≥ 1, got {max_nodes!r}")
        if not (isinstance(spacing, (int, float, np.floating, np.integer)) and math.isfinite(spacing) and spacing >= 0):
            raise ValueError(f"spacing: expected a finite number ≥ 0 (metres), got {spacing!r}")
        try:
            dt = np.dtype(dtype)
        except TypeError:
            raise ValueError(f"dtype: expected 'float16' or 'float32', got {dtype!r}") from None
        if dt not in (np.dtype(np.float16), np.dtype(np.float32)):
            raise ValueError(f"dtype: expected 'float16' or 'float32', got {dtype!r}")
        self.max_nodes = int(max_nodes)
        self.spacing = float(spacing)
        self.dtype = dt
        self._nodes: Deque[TrajectoryNode] = collections.deque(maxlen=self.max_nodes)
        self._next_index = 0
        # (nodes, cameras, stacked T_world_camera, indices), rebuilt after a change.
        self._stack: Optional[Tuple[list, list, np.ndarray, list]] = None
        # Changes so far: a stack built from the nodes as they were is kept
        # only if no change came while it was built.
        self._changes = 0
        self._init_lock()  # held to change the nodes, never while calling out

    # ------------------------------------------------------------ contents

    def __len__(self) -> int:
        return len(self._nodes)

    def __iter__(self) -> Iterator[TrajectoryNode]:
        """Nodes from the oldest to the newest."""
        return iter(tuple(self._nodes))

    def __getitem__(self, i: int) -> TrajectoryNode:
        """Node ``i``, oldest first (``-1`` is the newest)."""
        return self._nodes[i]

    @property
    def nodes(self) -> Tuple[TrajectoryNode, ...]:
        """The nodes, oldest first."""
        return tuple(self._nodes)

    @property
    def latest(self) -> Optional[TrajectoryNode]:
        """The newest node, or None when empty."""
        try:  # one look at the deque: a clear() in between cannot fail it
            return self._nodes[-1]
        except IndexError:
            return None

    @property
    def next_index(self) -> int:
        """The index the next added node will get. Record it where a
        footprint's path begins and pass it as ``older_than``."""
        return self._next_index

    @property
    def nbytes(self) -> int:
        """Bytes held by the nodes' arrays (feature grids, poses, transforms)."""
        return sum(n.nbytes for n in self.nodes)  # a copy: an add() meanwhile cannot stop the iteration

    def clear(self) -> None:
        """Drops every node (indices keep counting)."""
        with self._lock:
            self._nodes.clear()
            self._changed()

    def _changed(self) -> None:
        """Marks a change of the nodes (the lock held)."""
        self._stack = None
        self._changes += 1

    # -------------------------------------------------------------- adding

    def should_add(self, pose) -> bool:
        """Whether a node at ``pose`` would be added: the memory is empty, or
        the base is at least ``spacing`` from the last node's position, to
        within 1 µm (poses exactly ``spacing`` apart, such as 0.1 m steps,
        fall a rounding error short and were stored only every other time)."""
        x, y, _ = _pose(pose)
        newest = self.latest
        if newest is None:
            return True
        last = newest.pose
        return math.hypot(x - last[0], y - last[1]) >= self.spacing - 1e-6

    def add(self, pose, T_world_camera, camera: _core.Camera, features, timestamp: Optional[float] = None, *, force: bool = False) -> bool:
        """Adds a node when the robot has moved ``spacing`` since the last one
        (or ``force``); returns whether it was added.

        Args:
            pose: base pose ``(x, y, yaw)``, world frame.
            T_world_camera: 4×4 camera → world rigid transform (checked,
                tolerance 1e-6).
            camera: the image's ``Camera``.
            features: h×w×D patch feature grid (copied in the memory's dtype).
            timestamp: kept with the node.

        Raises:
            ValueError: a non-finite pose, a non-rigid transform, features not
                3-D or not finite (also after conversion: values beyond
                float16's range, 65504, need ``dtype="float32"``).
            TypeError: camera not a ``Camera``.

        Every argument is checked when the node is not added too, except the
        features' values (a finite check of the whole grid, made only when it
        is stored).
        """
        force = _args.flag("force", force)
        ts = None if timestamp is None else _args.real("timestamp", timestamp)
        p = np.array(_pose(pose), dtype=np.float64)
        # Everything but the features' values is checked whether or not the
        # node is added: a bad transform or camera used to pass unseen
        # whenever the pose was too close to the last node.
        T = _core.check_rigid_transform(T_world_camera, "T_world_camera")
        _args.camera("camera", camera)
        f = np.asarray(features)
        if f.ndim != 3 or f.size == 0:
            raise ValueError(f"features: expected a non-empty h×w×D array, got shape {f.shape}")
        if not np.issubdtype(f.dtype, np.floating):
            raise TypeError(f"features: expected a float array, got dtype {f.dtype}")
        if not force and not self.should_add(p):  # before the copy: most frames are not stored
            return False
        with np.errstate(over="ignore"):
            stored = np.ascontiguousarray(f, dtype=self.dtype).copy()
        if not np.isfinite(stored).all():
            hint = " (beyond float16's range? use dtype='float32')" if np.isfinite(f).all() else ""
            raise ValueError(f"features: expected finite values{hint}")
        stored.setflags(write=False)
        T.setflags(write=False)
        p.setflags(write=False)
        with self._lock:
            # Again: another thread may have added a node since.
            if not force and not self.should_add(p):
                return False
            self._nodes.append(TrajectoryNode(self._next_index, ts, p, T, camera, stored))
            self._next_index += 1
            self._changed()
        return True

    # ----------------------------------------------------------- footprint

    def recent_path(self, distance: float) -> Tuple[np.ndarray, int]:
        """The newest stretch of the nodes' path: the poses from the newest
        node back to the first node at least ``distance`` metres (summed
        along the path) behind it, oldest first.

        Returns:
            ``(path, first_index)``: k×3 poses, and the index of the first
            node of that stretch — pass it as ``older_than``. Empty memory:
            a 0×3 path and ``next_index``.
        """
        if not (math.isfinite(distance) and distance >= 0):
            raise ValueError(f"distance: expected a finite number ≥ 0, got {distance!r}")
        nodes = self.nodes
        if not nodes:
            return np.zeros((0, 3)), self._next_index
        k = len(nodes) - 1
        travelled = 0.0
        while k > 0 and travelled < distance:
            a, b = nodes[k - 1].pose, nodes[k].pose
            travelled += math.hypot(b[0] - a[0], b[1] - a[1])
            k -= 1
        return np.stack([n.pose for n in nodes[k:]]), nodes[k].index

    def select_viewpoint(
        self,
        path,
        width: float,
        length: float = 0.0,
        *,
        older_than: int,
        rho: float = DEFAULT_RHO,
        rule: str = "nearest",
        min_distance: Optional[float] = None,
        sample_spacing: Optional[float] = None,
    ) -> Optional[Viewpoint]:
        """The past view to project the footprint of ``path`` into (TARTS
        §3.5.1: a view is acceptable when the share of the footprint's
        points that project into its image exceeds ρ_proj; travrs accepts
        a share equal to it too).

        * **older than the footprint**: node index < ``older_than`` (the index
          of the node where the footprint's path begins, e.g. from
          ``recent_path`` or ``next_index`` recorded when it began);
        * **distance**: from the node's camera centre to the footprint centre
          (mean of its sample points), on the ground plane;
        * **nearest**: smallest distance, ties to the newer node;
        * **sees**: ``visible_fraction ≥ rho`` (see ``project_footprint``).

        ``rule="nearest"`` (default) returns the nearest older node that sees
        the footprint — the closest, most detailed view. ``rule="authors"``
        follows the authors' code: only candidates at least 1 m from the
        footprint centre, nearest first. ``min_distance`` overrides the rule's
        distance. The per-node test runs in Rust and stops at the first node
        that passes.

        Returns:
            ``Viewpoint(node, visible_fraction, distance)``, or None when no
            node qualifies.
        """
        if rule not in RULES:
            raise ValueError(f"rule: expected one of {RULES}, got {rule!r}")
        if min_distance is None:
            min_distance = AUTHORS_MIN_DISTANCE if rule == "authors" else 0.0
        if isinstance(older_than, bool) or not isinstance(older_than, (int, np.integer)):
            raise TypeError(f"older_than: expected a node index (int), got {older_than!r}")
        with self._lock:  # the nodes and the stack as of one moment
            stack, changes, next_index = self._stack, self._changes, self._next_index
            nodes = list(self._nodes) if stack is None else []
        # Beyond the newest node or below the oldest, the selection is the same (and fits 64 bits).
        older_than = max(-1, min(int(older_than), next_index))
        if stack is None:
            T = np.stack([n.T_world_camera for n in nodes]) if nodes else np.zeros((0, 4, 4))
            stack = (nodes, [n.camera for n in nodes], T, [n.index for n in nodes])
            with self._lock:
                if self._changes == changes:  # else a node came or went meanwhile: build it anew next time
                    self._stack = stack
        nodes, cams, T, idx = stack
        sel = _core.select_viewpoint(
            cams, T, idx, path, width, length,
            older_than=int(older_than), rho=rho, min_distance=min_distance, sample_spacing=sample_spacing,
        )
        if sel is None:
            return None
        pos, frac, dist = sel
        return Viewpoint(nodes[pos], frac, dist)


def _pose(pose) -> Tuple[float, float, float]:
    try:
        p = np.asarray(pose, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"pose: expected (x, y, yaw), got {pose!r}") from None
    if p.shape != (3,):
        raise ValueError(f"pose: expected (x, y, yaw), shape (3,), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"pose: expected finite (x, y, yaw), got {p.tolist()}")
    return float(p[0]), float(p[1]), float(p[2])
