"""Recordings for the `rerun <https://rerun.io>`_ viewer (``.rrd`` files).

:class:`RerunRecording` logs, per frame on the ``frame`` timeline (and the
``time`` timeline when frames have stamps: a duration for a video's
``index / fps``, a date and time for a bag's header stamps, which ROS counts
from the Unix epoch): the image, the traversable mask
(a segmentation image: 1 = traversable), the score map in colour, and, when
the frame has a pose, the robot's pose in the world frame (z up, the ground at
z = 0, ``docs/footprint.md``), the camera (extrinsic ``T_base_camera`` and
pinhole intrinsics, so the viewer places the image in 3-D) and, on each
applied adaptation update, the footprint polygon on the ground and the chosen
past view with the footprint drawn in it.

``rerun-sdk`` is an optional extra (``pip install travrs[rerun]``),
imported when a recording is opened. The file is written under a temporary
name and renamed when the recording is closed.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, List, Optional, Union

import numpy as np

from .io import PartFile

__all__ = ["RerunRecording"]


def _rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise ImportError("recording for rerun needs the 'rerun-sdk' package: pip install travrs[rerun]  "
                          "(or: pip install rerun-sdk)") from None
    if not hasattr(rr.RecordingStream, "set_time"):
        raise ImportError(f"rerun-sdk {getattr(rr, '__version__', '?')} is too old: pip install 'rerun-sdk>=0.23'")
    return rr


class RerunRecording:
    """A ``.rrd`` recording of a segmentation run.

    Args:
        path: the ``.rrd`` file to write.
        application: the rerun application id.
        clock: what the frames' stamps count: ``"relative"`` (seconds from
            the start, e.g. a video's ``index / fps``; the ``time`` timeline
            shows durations) or ``"epoch"`` (seconds since the Unix epoch, as
            ROS header stamps are; it shows dates and times).

    Raises:
        ImportError: ``rerun-sdk`` is not installed (with the install hint).
        ValueError: ``clock`` is neither.
    """

    CLOCKS = {"relative": "duration", "epoch": "timestamp"}

    #: The robot's path (``world/path``, logged on closing) keeps a position
    #: only this far (metres) from the last one kept: a robot standing still
    #: for hours adds nothing to it.
    PATH_SPACING = 0.01

    def __init__(self, path: Union[str, Path], application: str = "travrs", clock: str = "relative") -> None:
        if clock not in self.CLOCKS:
            raise ValueError(f"clock: expected one of {sorted(self.CLOCKS)}, got {clock!r}")
        self._time_kind = self.CLOCKS[clock]
        rr = _rerun()
        self.rr = rr
        self.path = Path(path)
        self._part = PartFile(self.path, ".part.rrd")
        try:  # interrupted here (Ctrl-C, a stop signal), the part file goes too
            self.rec = rr.RecordingStream(application)
            self.rec.save(str(self._part.tmp))
            self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        except BaseException:
            self._part.finish(False)
            raise
        self._path: List[List[float]] = []  # the robot's positions, PATH_SPACING apart
        self._extrinsic_logged = False
        self.frames = 0

    def log_frame(self, frame: Any, result: Any, method: str, event: Any = None,
                  T_base_camera: Optional[np.ndarray] = None) -> None:
        """Logs one frame (a :class:`travrs.sources.SourceFrame`, or anything
        with ``index``, ``image``, ``stamp``, ``pose``, ``camera``) and its
        segmentation result; ``event`` is a prototype update or None: an
        object with ``update`` (a :class:`travrs.AdapterUpdate`),
        ``past_image`` and ``footprint`` (the chosen past view and the
        footprint's mask in it, or None), ``width`` and ``length`` (the
        robot's, metres) and ``path`` (the ``N×3`` world ``x, y, yaw`` poses
        whose footprint updated the prototype, :attr:`travrs.OnlineAdapter.last_path`,
        or None), as the command line's adaptation step makes them."""
        from .plots import colourize

        rr, rec = self.rr, self.rec
        rec.set_time("frame", sequence=int(frame.index))
        if frame.stamp is not None:
            rec.set_time("time", **{self._time_kind: float(frame.stamp)})
        posed = frame.pose is not None and T_base_camera is not None and frame.camera is not None
        base = "world/robot/camera/image" if posed else "image"
        if posed:
            x, y, yaw = (float(v) for v in frame.pose)
            rec.log("world/robot", rr.Transform3D(translation=[x, y, 0.0],
                                                  rotation=rr.RotationAxisAngle(axis=[0, 0, 1], radians=yaw)))
            if not self._path or math.hypot(x - self._path[-1][0], y - self._path[-1][1]) >= self.PATH_SPACING:
                self._path.append([x, y, 0.0])
            rec.log("world/trajectory", rr.Points3D([[x, y, 0.0]], radii=0.03))
            if not self._extrinsic_logged:
                T = np.asarray(T_base_camera, np.float64)
                rec.log("world/robot/camera", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
                self._extrinsic_logged = True
            cam = frame.camera
            rec.log("world/robot/camera/image", rr.Pinhole(image_from_camera=np.asarray(cam.K, np.float64),
                                                          resolution=[int(cam.width), int(cam.height)]))
        rec.log(f"{base}/rgb", rr.Image(frame.image))
        rec.log(f"{base}/traversable", rr.SegmentationImage(np.asarray(result.mask, np.uint8)))
        if method == "tarts":
            score = colourize(result.similarity, 0.0, 1.0, "magma")
        else:
            score = colourize(result.probability, 0.0, 1.0, "viridis")
        rec.log("score", rr.Image(score))
        if event is not None:
            u = event.update
            if u is not None and posed and event.path is not None and len(event.path) > 0:
                from . import _core

                path = np.asarray(event.path, np.float64)
                polys = _core.footprint_polygons(path, float(event.width), float(event.length))
                strips = [np.c_[np.r_[p, p[:1]], np.zeros(len(p) + 1)] for p in polys]
                rec.log("world/footprint", rr.LineStrips3D(strips, colors=[255, 60, 200], radii=0.01))
            if event.past_image is not None:
                rec.log("past_view/rgb", rr.Image(event.past_image))
                if event.footprint is not None:
                    rec.log("past_view/footprint", rr.SegmentationImage(np.asarray(event.footprint, np.uint8)))
        self.frames += 1

    def close(self, ok: bool = True) -> Path:
        """Finishes the file and renames it into place (``ok``), or deletes
        it (a run that failed, or a recording that cannot be finished);
        returns its path."""
        rr, rec = self.rr, self.rec

        def finish_stream() -> None:
            if ok and len(self._path) > 1:
                rec.log("world/path", rr.LineStrips3D([self._path], colors=[80, 160, 255], radii=0.02), static=True)
            if ok:
                rec.flush()
            rec.disconnect()

        return self._part.finish(ok, finish_stream)

    def __enter__(self) -> "RerunRecording":
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(exc_type is None)
