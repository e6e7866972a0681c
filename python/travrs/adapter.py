"""The online adaptation loop of TARTS (§3.5): footprint-supervised EMA
updates of the traversability prototype while the robot drives.

:class:`OnlineAdapter` wraps a segmenter (:class:`travrs.PrototypeSegmenter`
or anything with its ``segment`` / ``update`` / ``prototype`` interface).
Each :meth:`OnlineAdapter.step` segments the frame (§3.4) and stores the
frame's patch features with its pose and camera in a
:class:`travrs.TrajectoryMemory` (§3.5.1: a FIFO of L nodes, one every d
metres). Every ``update_every`` metres travelled (d_extract) it

1. takes the footprint of the path driven since the last update (the poses
   passed to ``step`` from the last update to now, inclusive; the robot's
   ``width`` and body ``length``);
2. chooses a past view older than that path which sees at least ``rho`` of
   the footprint (:meth:`TrajectoryMemory.select_viewpoint`, §3.5.1);
3. projects the footprint into it (:func:`travrs.project_footprint`),
   downsamples the mask to the patch grid by majority
   (:func:`travrs.patch_mask`, §3.5.2) and averages the view's stored
   features under it (:func:`travrs.masked_mean`, the f_new of §3.5.2);
4. applies the EMA ``p ← α·p + (1 − α)·f_new`` (``segmenter.update``,
   §3.5.2, α = ``momentum``).

Every due update is logged as an :class:`AdapterUpdate` in
:attr:`OnlineAdapter.updates`: which node, its visible fraction, the number
of patches, the prototype's change — or why no update happened. The log
keeps at least the last ``log_size`` entries and at most a quarter more
(10,000 by default: at one update per 0.5 m, the last 5 km; about 0.5 kB
each), and ``logged`` /
``applied_count`` count every entry, so that a robot driving for hours
keeps bounded memory. The path since the last update holds at most
``MAX_PATH_POSES`` poses (standing still, it is thinned, keeping its ends).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, List, Optional

import numpy as np

from . import _args, _core
from ._locking import Locked
from .trajectory import TrajectoryMemory, world_from_base

#: Most poses kept in the path since the last update (see ``OnlineAdapter.step``).
MAX_PATH_POSES = 2048

__all__ = ["OnlineAdapter", "AdapterUpdate", "NORMALIZATIONS", "VIEWPOINT_RULES"]

#: ``normalize`` options: "none" (the paper's EMA, §3.5.2 eq. 7) or "l2" (the authors' code).
NORMALIZATIONS = ("none", "l2")
#: ``viewpoint`` options: "nearest" (default) or "authors" (≥ 1 m from the footprint, nearest first).
VIEWPOINT_RULES = ("nearest", "authors")


@dataclass(frozen=True)
class AdapterUpdate:
    """One entry of the adaptation log: an update that was due (or a frame
    that could not be used), and what came of it.

    Attributes:
        step: the ``step()`` call (0-based) at which it happened.
        stamp: that frame's time stamp (None if not given).
        applied: whether the prototype was updated.
        reason: "" when applied, else why not.
        travelled: metres driven since the previous update (the path's length).
        path_poses: poses in the footprint's path.
        node: index of the chosen trajectory node (None when none was chosen).
        node_stamp: that node's time stamp.
        visible_fraction: share of the footprint's sample points the chosen
            view sees (when no view qualifies: the best share among the
            candidates, 0 when there is none).
        distance: metres from the chosen view's camera to the footprint centre.
        mask_pixels: footprint pixels in the chosen view.
        patches: patches positive by majority (|M_patch+| of §3.5.2).
        change: L2 norm of the prototype's change (for ``normalize="l2"``,
            of the unit-norm prototype's change).
    """

    step: int
    stamp: Optional[float]
    applied: bool
    reason: str
    travelled: float = 0.0
    path_poses: int = 0
    node: Optional[int] = None
    node_stamp: Optional[float] = None
    visible_fraction: float = 0.0
    distance: float = float("nan")
    mask_pixels: int = 0
    patches: int = 0
    change: float = 0.0


class OnlineAdapter(Locked):
    """TARTS online prototype adaptation (§3.5) around a segmenter.

    Args:
        segmenter: a :class:`travrs.PrototypeSegmenter` (``segment(image)``
            returning ``.features``; ``update(feature, momentum)``;
            ``prototype``).
        T_base_camera: 4×4 extrinsic, camera optical frame → base frame.
        width: robot width, metres (the footprint's width).
        length: robot body length, metres (0: only the swept strip between
            poses; > 0 adds the body rectangle at each pose).
        update_every: d_extract, metres travelled between updates (paper: 0.5).
        momentum: α of the EMA (paper: 0.9).
        max_nodes: L, trajectory-memory length (paper: 30).
        spacing: d, metres between stored nodes (paper: 0.1; to within 1 µm).
        rho: ρ_proj, the share of the footprint a view must see (paper: 0.95).
        camera: the default :class:`travrs.Camera` for ``step`` calls that
            pass none.
        viewpoint: "nearest" (the nearest older view that sees the footprint)
            or "authors" (the authors' code: candidates at least 1 m from the
            footprint centre, nearest first).
        normalize: "none" (the paper's EMA, §3.5.2 eq. 7, on raw features) or "l2" (the
            authors' code: prototype and f_new L2-normalised before the EMA).
        feature_dtype: storage type of the memory's feature grids,
            "float16" (half the memory) or "float32".
        majority: patch-mask threshold — a patch is positive when more than
            this share of its area is footprint (0.5: the paper's majority).
        max_jump: metres; a pose further than this from the previous one
            (odometry reset, teleport) restarts the footprint path instead of
            joining the two poses with a quadrilateral.
        sample_spacing: metres between the footprint sample points used for
            visibility (default width / 8, see ``project_footprint``).
        log_size: entries :attr:`updates` keeps at least (the most recent;
            when 1.25 times as many are held the older are dropped,
            ``logged`` still counts them).

    Raises:
        ValueError / TypeError: parameters out of range, a segmenter without
        the interface, a non-rigid ``T_base_camera``, a ``camera`` that is
        not a ``travrs.Camera``.

    Threads: an adapter may be shared (a ROS 2 node's callbacks on a
    multi-threaded executor). Each ``step`` runs whole: a ``step`` (or
    ``reset_path``) called while another thread's runs waits for it, so the
    state is always that of some order of the calls. The frames of one
    drive must still come in order: from several threads at once, they are
    taken in the order the threads get there, which nothing fixes. Call
    ``step`` from one thread (a mutually exclusive callback group) to keep
    the order.
    """

    def __init__(
        self,
        segmenter: Any,
        T_base_camera: Any,
        width: float,
        length: float,
        update_every: float = 0.5,
        momentum: float = 0.9,
        max_nodes: int = 30,
        spacing: float = 0.1,
        rho: float = 0.95,
        *,
        camera: Any = None,
        viewpoint: str = "nearest",
        normalize: str = "none",
        feature_dtype: str = "float16",
        majority: float = 0.5,
        max_jump: float = 1.0,
        sample_spacing: Optional[float] = None,
        log_size: int = 10_000,
    ) -> None:
        for attr in ("segment", "update"):
            if not callable(getattr(segmenter, attr, None)):
                raise TypeError(f"segmenter: expected an object with segment() and update(), missing {attr}()")
        self.segmenter = segmenter
        self.T_base_camera = _core.check_rigid_transform(T_base_camera, "T_base_camera")
        self.width = _args.positive("width", width)
        self.length = _args.positive("length", length, allow_zero=True)
        self.update_every = _args.positive("update_every", update_every)
        self.momentum = _args.real("momentum", momentum, lo=0.0, hi=1.0)
        self.rho = _args.real("rho", rho, lo=0.0, hi=1.0)
        self.majority = _args.real("majority", majority, lo=0.0, hi=1.0, hi_open=True)
        self.max_jump = _args.positive("max_jump", max_jump)
        self.log_size = _args.integer("log_size", log_size, 1, 1 << 40)
        self.sample_spacing = None if sample_spacing is None else _args.positive("sample_spacing", sample_spacing)
        self.viewpoint = _args.choice("viewpoint", viewpoint, VIEWPOINT_RULES)
        self.normalize = _args.choice("normalize", normalize, NORMALIZATIONS)
        self.camera = None if camera is None else _args.camera("camera", camera)
        sp = _args.positive("spacing", spacing, allow_zero=True)
        try:  # stored when the robot has moved `spacing`, to within 1 µm (TrajectoryMemory.should_add)
            self.memory = TrajectoryMemory(max_nodes, sp, feature_dtype)
        except ValueError as e:  # the memory's "dtype" is this constructor's feature_dtype
            msg = str(e)
            raise ValueError("feature_dtype" + msg[len("dtype"):] if msg.startswith("dtype:") else msg) from None
        #: The adaptation log, oldest first: a list of at least the last
        #: ``log_size`` entries (trimmed to that whenever it reaches 1.25
        #: times as many), so that hours of driving keep a few MB.
        self.updates: List[AdapterUpdate] = []
        #: Entries ever logged, and those applied (including ones the log
        #: no longer holds).
        self.logged = 0
        self.applied_count = 0
        #: The poses of the latest due update's footprint path (None before one).
        self.last_path: Optional[np.ndarray] = None
        self.steps = 0
        self._path: List[np.ndarray] = []  # poses since the last update (the first is the last update's)
        self._path_start = 0  # memory index of the first node not older than the path
        self._travelled = 0.0
        self._init_lock()  # held for a whole step()

    # ------------------------------------------------------------------

    def __repr__(self) -> str:
        return (
            f"OnlineAdapter(width={self.width}, length={self.length}, update_every={self.update_every}, "
            f"momentum={self.momentum}, max_nodes={self.memory.max_nodes}, spacing={self.memory.spacing}, "
            f"rho={self.rho}, viewpoint={self.viewpoint!r}, normalize={self.normalize!r}, "
            f"steps={self.steps}, updates={self.applied_count}/{self.logged})"
        )

    @property
    def applied(self) -> List[AdapterUpdate]:
        """The log entries whose update was applied."""
        return [u for u in self.updates if u.applied]

    def _log(self, entry: AdapterUpdate) -> None:
        """Appends to the log; at 1.25 ``log_size`` entries it is cut back to
        the last ``log_size`` (in amortised constant time, and the log stays
        a list, sliced and indexed as before)."""
        self.updates.append(entry)
        self.logged += 1
        self.applied_count += entry.applied
        if len(self.updates) >= self.log_size + max(1, self.log_size // 4):
            del self.updates[: len(self.updates) - self.log_size]

    def reset_path(self) -> None:
        """Forgets the path since the last update (e.g. after relocalisation);
        the memory is kept."""
        with self._lock:
            self._restart_path()

    def _restart_path(self) -> None:
        """:meth:`reset_path`, the lock held."""
        self._path = []
        self._travelled = 0.0

    def step(self, image: np.ndarray, pose: Any, camera: Any = None, stamp: Optional[float] = None) -> Any:
        """Processes one frame: segments it and, when ``update_every`` metres
        have been driven since the last update, updates the prototype.

        Args:
            image: H×W×3 uint8 RGB.
            pose: the robot base pose ``(x, y, yaw)`` in the world frame when
                the image was taken.
            camera: the image's :class:`travrs.Camera` (default: the one given
                to the constructor).
            stamp: the frame's time stamp (kept in the memory and the log).

        Returns:
            The segmenter's result for this frame (segmented with the
            prototype as it was before this step's update).

        A pose with NaN or infinite values, or with |x| or |y| beyond
        ``MAX_POSE_COORDINATE`` (1e9 m, which the footprint refuses), is not
        an error: the frame is segmented, but not stored, the footprint path
        restarts, and the log gets an entry saying so.

        Raises:
            TypeError: a pose that is not numbers; a camera that is not a
                ``travrs.Camera``.
            ValueError: a pose that is not three numbers; no camera.
        """
        cam = _args.camera("camera", camera) if camera is not None else self.camera
        if cam is None:
            raise ValueError("camera: no camera given to step() and none to the constructor")
        try:
            p = np.asarray(pose, dtype=np.float64)
        except (TypeError, ValueError):
            raise TypeError(f"pose: expected (x, y, yaw), three numbers, got {pose!r}") from None
        if p.shape != (3,):
            raise ValueError(f"pose: expected (x, y, yaw), shape (3,), got shape {p.shape}")
        shape = np.shape(image)
        if len(shape) >= 2 and (cam.width, cam.height) != (shape[1], shape[0]):
            raise ValueError(f"camera: calibrated for {cam.width}×{cam.height}, but the image is {shape[1]}×{shape[0]}")
        with self._lock:  # one step at a time: the path, the memory and the log follow the calls' order
            return self._step(image, p, cam, stamp)

    def _step(self, image: np.ndarray, p: np.ndarray, cam: Any, stamp: Optional[float]) -> Any:
        """The step of :meth:`step` on checked arguments, the lock held."""
        result = self.segmenter.segment(image)
        k = self.steps
        self.steps += 1
        if not np.all(np.isfinite(p)):
            self._restart_path()
            self._log(AdapterUpdate(k, stamp, False, f"pose is not finite: {p.tolist()}; frame not stored"))
            return result
        if max(abs(p[0]), abs(p[1])) > _core.MAX_POSE_COORDINATE:
            # The footprint refuses such poses; stored, they failed every later update.
            self._restart_path()
            self._log(AdapterUpdate(
                k, stamp, False, f"pose {p.tolist()} is beyond ±{_core.MAX_POSE_COORDINATE:g} m (not metres?); frame not stored"))
            return result
        T_wc = world_from_base(p) @ self.T_base_camera
        if self._path:
            jump = math.hypot(p[0] - self._path[-1][0], p[1] - self._path[-1][1])
            if jump > self.max_jump:
                self._log(AdapterUpdate(
                    k, stamp, False, f"pose jumped {jump:.2f} m (> max_jump {self.max_jump} m); footprint path restarted"))
                self._restart_path()
            else:
                self._travelled += jump
        if not self._path:
            # The path starts here; only nodes stored before this frame are older than it.
            self._path_start = self.memory.next_index
        self._path.append(p)
        if len(self._path) > MAX_PATH_POSES:
            # Standing (or turning on the spot) for long: every other pose
            # goes, the first and the last stay, so the path stays bounded.
            self._path = self._path[:1] + self._path[1:-1:2] + self._path[-1:]
        # Due once update_every is reached, up to 1 µm of rounding (0.1 m steps
        # summed five times give 0.49999999999999994).
        due = self._travelled >= self.update_every - 1e-6
        if due:
            self._log(self._update(k, stamp))
            # The next path starts at this pose: views stored before this frame are older.
            self._path = [p]
            self._travelled = 0.0
            self._path_start = self.memory.next_index
        self.memory.add(p, T_wc, cam, result.features, stamp)
        return result

    # ------------------------------------------------------------------

    def _update(self, k: int, stamp: Optional[float]) -> AdapterUpdate:
        """The update of the module docstring (view, mask, patch mask, f_new,
        EMA) for the current path; returns its log entry."""
        path = self.last_path = np.stack(self._path)
        entry = AdapterUpdate(k, stamp, False, "", travelled=self._travelled, path_poses=len(path))
        sel = self.memory.select_viewpoint(
            path, self.width, self.length, older_than=self._path_start, rho=self.rho, rule=self.viewpoint,
            sample_spacing=self.sample_spacing,
        )
        if sel is None:
            return self._no_view(entry, path)
        node = sel.node
        entry = replace(entry, node=node.index, node_stamp=node.timestamp,
                        visible_fraction=float(sel.visible_fraction), distance=float(sel.distance))
        mask, _ = _core.project_footprint(node.camera, node.T_world_camera, path, self.width, self.length,
                                          sample_spacing=self.sample_spacing)
        h, w = node.features.shape[:2]
        pm = _core.patch_mask(mask, (h, w), self.majority)
        entry = replace(entry, mask_pixels=int(mask.sum()), patches=int(pm.sum()))
        f_new = _core.masked_mean(node.features, pm)
        if f_new is None:
            return replace(entry, reason=(
                f"the footprint ({entry.mask_pixels} pixels) covers no patch of the {h}×{w} grid by majority"))
        try:
            change = self._ema(np.asarray(f_new, np.float64))
        except ValueError as e:
            return replace(entry, reason=f"update refused: {e}")
        return replace(entry, applied=True, change=change)

    def _no_view(self, entry: AdapterUpdate, path: np.ndarray) -> AdapterUpdate:
        """The log entry when no stored view qualifies: why, and the best
        visible share among the older views."""
        older = [n for n in self.memory if n.index < self._path_start]
        if not older:
            return replace(entry, reason="no stored view is older than the footprint")
        fr = [
            _core.visible_fraction(n.camera, n.T_world_camera, path, self.width, self.length,
                                   sample_spacing=self.sample_spacing)
            for n in older
        ]
        j = int(np.argmax(fr))
        rule = " at least 1 m from the footprint" if self.viewpoint == "authors" else ""
        return replace(entry, visible_fraction=float(fr[j]), reason=(
            f"no view{rule} sees >= {self.rho:g} of the footprint ({len(older)} older views; best, at any "
            f"distance: {fr[j]:.3f} at node {older[j].index})"))

    def _ema(self, f: np.ndarray) -> float:
        """``segmenter.update`` with the chosen normalisation; returns the change."""
        if self.normalize == "none":
            return float(self.segmenter.update(f, self.momentum))
        # "l2": the authors' p ← α p/|p| + (1 − α) f/|f|. Cosine scores do not
        # depend on the prototype's scale, so updating p with |p|·f/|f| (the
        # same EMA, scaled by |p|) gives the same direction without touching
        # the segmenter's prototype; the change is reported on the unit scale.
        nf = float(np.linalg.norm(f))
        if not nf > 0:
            raise ValueError("f_new is the zero vector; it has no direction to normalise")
        P = np.atleast_2d(np.asarray(self.segmenter.prototype, np.float64))
        norms = np.linalg.norm(P, axis=1)
        j = int(np.argmax(P @ f / (norms * nf))) if len(P) > 1 else 0  # the prototype update() picks
        return float(self.segmenter.update(norms[j] * f / nf, self.momentum)) / float(norms[j])
