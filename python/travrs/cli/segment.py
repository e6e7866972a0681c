"""``travrs segment``: masks, score maps, overlays and a timing log for
images, a folder, a video, a ROS bag, a camera or a stream."""

from __future__ import annotations

import argparse
import contextlib
import math
import socket
import sys
import io as _io
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ._common import (AtomicVideoWriter, BackgroundWriter, Console, UsageError, add_common_options, check_outputs,
                      check_recording, open_recording, open_server, output_dir, signals_end_input)
from ._pipelines import Adaptation, check_camera, check_reference, make_backbone, make_tarts, reference_from_window

GEN_STAGES = ("superpixels", "descriptors", "cues", "em", "paint", "post_filter")
TARTS_STAGES = ("slic", "alignment", "similarity", "threshold", "paint")


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "segment",
        help="segment images, a folder, a video, a ROS bag, a camera or a stream",
        description="Segments every frame of INPUT (image files, a folder of images, a video file, a ROS 1/2 "
        "bag, or a live input: a camera device such as /dev/video0, a stream URL such as rtsp://host/path or a "
        "GStreamer pipeline ending in appsink, read "
        "until it ends, --max-frames, or Ctrl-C, which ends the input and lets the run finish its outputs; a "
        "second Ctrl-C interrupts) and writes, in --out: masks/NAME.png (255 = traversable), scores/NAME.npy (float32: the log "
        "posterior ratio for the generative model, the normalised similarity for TARTS; what `travrs eval "
        "--roc` sweeps), maps/NAME.png (the posterior or similarity in colour), overlays/NAME.png for images or "
        "overlay.mp4 for a video, bag or live input, timings.csv (one line per frame) and run.json.",
    )
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="image files, one folder, one video, one bag, or one camera or stream")
    p.add_argument("--method", required=True, choices=("generative", "tarts"), help="which method")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default ./travrs-out)")
    g = p.add_argument_group("generative model")
    g.add_argument("--temporal", action="store_true", help="video mode (§3.2): carry the fit from frame to frame")
    g.add_argument("--superpixels", choices=("felzenszwalb", "slic"), default=None,
                   help="superpixels (default felzenszwalb, the paper's; slic takes --n-segments and --compactness)")
    t = p.add_argument_group("TARTS")
    t.add_argument("--reference", default=None, metavar="IMG",
                   help="reference image of the traversable terrain, any size of at least 16×16 (used as it is: "
                   "its patch features are averaged). Default: the crop under the safe window of the first frame")
    t.add_argument("--model", default=None, metavar="ONNX", help="DINO ViT in ONNX (default: HandcraftedBackbone)")
    t.add_argument("--n-segments", type=int, default=None,
                   help="SLIC superpixels (default 400; also for the generative model with --superpixels slic)")
    t.add_argument("--compactness", type=float, default=None, help="SLIC compactness (default 30; as --n-segments)")
    t.add_argument("--threshold", default=None, choices=("valley", "otsu", "mean", "median", "valley-code"),
                   help="threshold of the similarity (default valley: valley-emphasis Otsu)")
    t.add_argument("--no-adapt", action="store_true",
                   help="no online adaptation, though the bag has odometry (with --odom-topic)")
    t.add_argument("--robot-width", type=float, default=None,
                   help="footprint width, metres, for online adaptation (default 0.5)")
    t.add_argument("--robot-length", type=float, default=None,
                   help="robot body length, metres, for online adaptation (default 0)")
    b = p.add_argument_group("ROS bags")
    b.add_argument("--image-topic", default=None, help="sensor_msgs/Image or CompressedImage topic "
                   "(default: the bag's only image topic)")
    b.add_argument("--odom-topic", default=None, help="nav_msgs/Odometry topic (poses: TARTS's online adaptation, "
                   "the frames' places in a --rerun recording)")
    b.add_argument("--camera-info-topic", default=None, help="sensor_msgs/CameraInfo topic (the camera; with "
                   "--odom-topic, this or --camera is needed)")
    b.add_argument("--camera", default=None, metavar="FILE[:camN]",
                   help="the camera's calibration file, in place of --camera-info-topic: OpenCV or ROS calibration "
                   "YAML (or FileStorage XML/JSON), or a Kalibr camera chain (FILE:cam1 picks one of several)")
    b.add_argument("--base-frame", default=None, help="the frame on the ground under the robot, with --odom-topic "
                   "(default: the odometry's child frame)")
    v = p.add_argument_group("live inputs (a camera device or a stream)")
    v.add_argument("--every-frame", action="store_true",
                   help="segment every frame in turn, however far behind that falls (default: the newest frame "
                   "each time, the ones that came meanwhile dropped and counted)")
    o = p.add_argument_group("outputs")
    o.add_argument("--max-frames", type=int, default=None, metavar="N", help="stop after N frames")
    o.add_argument("--no-overlays", action="store_true", help="no overlay images or video")
    o.add_argument("--no-maps", action="store_true", help="no colour maps (maps/)")
    o.add_argument("--no-scores", action="store_true", help="no score arrays (scores/)")
    o.add_argument("--figures", type=int, default=0, metavar="EVERY",
                   help="also write the method's figures for every EVERY-th frame to figures/: generative, the cue "
                   "histograms with the fitted mixture and the posterior; TARTS, the similarity with the threshold "
                   "on the score histogram (default 0: none)")
    o.add_argument("--serve", default=None, metavar="[HOST:]PORT",
                   help="also serve each frame's overlay live, as motion JPEG, at http://HOST:PORT/ for a browser "
                   "(HOST 127.0.0.1 by default: this machine only; 0.0.0.0 for every network; PORT 0: any free port)")
    o.add_argument("--rerun", default=None, metavar="FILE.rrd",
                   help="also record frames, masks, scores, footprints and poses for the rerun viewer "
                   "(pip install travrs[rerun])")
    add_common_options(p)
    p.set_defaults(func=run, command="segment")


#: The overlay video's rate when the input gives none (a bag without two
#: image messages), and the bounds put on a live input's announced rate and
#: a bag's rate, which can be anything. A video file keeps its own rate up to
#: MP4V_MAX_FPS, the most the MPEG-4 (``mp4v``) writer takes (its time
#: base's denominator is 16 bits); above, the figure is a container's time
#: base rather than a frame rate.
DEFAULT_VIDEO_FPS = 10.0
VIDEO_FPS_RANGE = (1.0, 120.0)
MP4V_MAX_FPS = 65535.0


def overlay_fps(kind: str, fps: Optional[float]) -> float:
    """The overlay video's frame rate for an input of kind ``kind``
    (``Source.kind``) and rate ``fps`` (``Source.fps``): a video file's own
    rate (its frames are stamped index / fps, so at that rate the overlay
    has one frame per frame and lasts as long as the input; a 240 fps video
    capped at 120 played at half speed), else the rate within
    :data:`VIDEO_FPS_RANGE`, or :data:`DEFAULT_VIDEO_FPS` without one.
    Frames are placed by their stamps (``AtomicVideoWriter.write``), so the
    video plays in real time at any rate at or above the input's."""
    if fps is None or not np.isfinite(fps) or fps <= 0:
        return DEFAULT_VIDEO_FPS
    if kind == "video" and fps <= MP4V_MAX_FPS:
        return float(fps)
    lo, hi = VIDEO_FPS_RANGE
    return float(min(max(fps, lo), hi))


def _save_npy(path: Path, a: np.ndarray) -> Path:
    from ..io import write_bytes_atomic

    buf = _io.BytesIO()
    np.save(buf, np.ascontiguousarray(a, dtype=np.float32))
    return write_bytes_atomic(path, buf.getvalue())


def _frame_files(out: Path, name: str, args: argparse.Namespace, tarts: bool, video_out: bool,
                 figures: bool) -> Dict[str, Path]:
    """Where the outputs of frame ``name`` go, by kind (the one layout of
    the folders: the writer and the up-front check both use it); ``figures``:
    whether this frame writes figures (``adaptation`` only when an update
    was applied at it)."""
    f = {"mask": out / "masks" / f"{name}.png"}
    if not args.no_scores:
        f["scores"] = out / "scores" / f"{name}.npy"
    if not args.no_maps:
        f["map"] = out / "maps" / f"{name}.png"
    if not args.no_overlays and not video_out:
        f["overlay"] = out / "overlays" / f"{name}.png"
    if figures:
        for k in ("similarity", "adaptation") if tarts else ("cues", "posterior"):
            f[k] = out / "figures" / f"{name}_{k}.png"
    return f


def _run_files(out: Path, video_out: bool) -> Dict[str, Path]:
    """The files of the whole run, by kind."""
    f = {"timings": out / "timings.csv", "run": out / "run.json"}
    if video_out:
        f["video"] = out / "overlay.mp4"
    return f


#: The defaults of the options that apply to one method or one setting only
#: (given as None to the parser, so that an option the user typed is seen).
METHOD_DEFAULTS = {"superpixels": "felzenszwalb", "n_segments": 400, "compactness": 30.0, "threshold": "valley",
                   "robot_width": 0.5, "robot_length": 0.0}


def _given(args: argparse.Namespace, name: str) -> bool:
    """Whether the user typed option ``name`` (its default is None or False)."""
    v = getattr(args, name)
    return v is not None and v is not False


def ineffective_options(args: argparse.Namespace) -> List[Tuple[Tuple[str, ...], str]]:
    """``(options, why)`` for the options of ``segment`` (their ``args``
    names) that would have no effect with this run's method and other
    options, whether given or not, judged from the options as parsed
    (before ``METHOD_DEFAULTS`` are filled in). Odometry serves TARTS's
    online adaptation and places the frames in a ``--rerun`` recording; the
    robot's size is the footprint the adaptation projects. (The bag
    options without a bag, and the camera and base frame without
    ``--odom-topic``, are ``travrs.sources.open_source``'s to refuse.)"""
    tarts = args.method == "tarts"
    adapts = tarts and args.odom_topic is not None and not args.no_adapt
    without_poses = "--method generative and no --rerun" if not tarts else "--no-adapt and no --rerun"
    rules = [
        (("temporal", "superpixels"), tarts, "applies to --method generative only"),
        (("reference", "model", "threshold", "no_adapt", "robot_width", "robot_length"), not tarts,
         "applies to --method tarts only"),
        (("n_segments", "compactness"), not tarts and args.superpixels != "slic",
         "applies to --method tarts, or to the generative model with --superpixels slic"),
        (("no_adapt",), tarts and args.odom_topic is None,
         "has no effect without --odom-topic (online adaptation needs a bag's odometry: without it there is "
         "none to turn off)"),
        (("robot_width", "robot_length"), tarts and not adapts,
         "has no effect without online adaptation, which needs --odom-topic and no --no-adapt (the robot's "
         "size is that of the footprint the adaptation projects)"),
        (("serve",), args.no_overlays, "has no effect with --no-overlays (the overlays are what it serves)"),
        (("odom_topic",), not adapts and not args.rerun,
         f"has no effect with {without_poses} (odometry drives TARTS's online adaptation and places the "
         "frames in a --rerun recording)"),
    ]
    return [(names, why) for names, ineffective, why in rules if ineffective]


def method_options(args: argparse.Namespace) -> None:
    """Refuses an option the user typed that would have no effect with the
    chosen method and the other options (``ineffective_options``; it used
    to be ignored without a word), then fills in the defaults of
    ``METHOD_DEFAULTS``."""
    for names, why in ineffective_options(args):
        for name in names:
            if _given(args, name):
                raise UsageError(f"--{name.replace('_', '-')}: {why}")
    for name, default in METHOD_DEFAULTS.items():
        if getattr(args, name) is None:
            setattr(args, name, default)


def run(args: argparse.Namespace, console: Console) -> int:
    from ..sources import open_source

    tarts = args.method == "tarts"
    method_options(args)
    if args.figures < 0:
        raise UsageError(f"--figures: expected an integer >= 0, got {args.figures}")
    if not 1 <= args.n_segments < 2**31:
        raise UsageError(f"--n-segments: expected an integer in [1, 2**31), got {args.n_segments}")
    if not (math.isfinite(args.compactness) and args.compactness > 0):
        raise UsageError(f"--compactness: expected a finite number > 0, got {args.compactness}")
    if not (math.isfinite(args.robot_width) and math.isfinite(args.robot_length)
            and args.robot_width > 0 and args.robot_length >= 0):
        raise UsageError(f"--robot-width/--robot-length: expected width > 0 and length >= 0, got "
                         f"{args.robot_width}, {args.robot_length}")
    out = output_dir(args.out, "travrs-out")
    # Everything about the input is checked before anything is written.
    camera = check_camera(args.camera)
    src = open_source(args.inputs, image_topic=args.image_topic, odom_topic=args.odom_topic,
                      camera_info_topic=args.camera_info_topic, camera=camera, base_frame=args.base_frame,
                      max_frames=args.max_frames, every_frame=args.every_frame,
                      # TARTS needs one 16×16 patch; the safe window needs 3 columns and 8 rows
                      min_size=(16, 16) if tarts else (3, 8))
    with src:  # a live input's capture, opened to check it, is released also when a later check refuses the run
        return _segment(args, console, src, camera, tarts, out)


def _segment(args: argparse.Namespace, console: Console, src: Any, camera: Any, tarts: bool, out: Path) -> int:
    """``run`` once the input is open."""
    from .. import GenerativeSegmenter
    from ..io import write_image
    from .. import plots
    from ..plots import colourize, inset, overlay
    from ..report import CsvRowWriter, write_json

    reference = check_reference(args.reference) if tarts else None
    backbone = make_backbone(args.model) if tarts else None
    video_out = src.kind in ("video", "rosbag", "live") and not args.no_overlays
    # Every path the run will write, checked before it writes any: a folder
    # that is a file, a file name taken by a folder, a read-only folder, an
    # input the outputs would overwrite. (Figures: checked for every frame,
    # as a bag's frames without a pose shift which frames write them.)
    inputs = src.files + [Path(v) for v in (args.reference, args.model) if v]
    run_files = _run_files(out, video_out)
    frame_dirs = sorted({q.parent for q in _frame_files(out, "_", args, tarts, video_out, bool(args.figures)).values()})
    check_outputs("--out", list(run_files.values())
                  + [q for n in src.names or () for q in _frame_files(out, n, args, tarts, video_out,
                                                                        bool(args.figures)).values()],
                  folders=frame_dirs, inputs=inputs)
    rerun = check_recording(args.rerun, inputs)  # the file is made with the output folder
    recorder: Any = None

    console.print(f"travrs segment: {src.description}, method {args.method}" +
                  (f", online adaptation ({'odometry' if src.has_poses else ''})" if tarts and src.has_poses and not args.no_adapt else ""))
    seg: Any = None
    adaptation: Optional[Adaptation] = None
    ref_box = None
    if not tarts:
        slic = {"n_segments": args.n_segments, "compactness": args.compactness} if args.superpixels == "slic" else {}
        seg = GenerativeSegmenter(temporal=args.temporal, superpixels=args.superpixels, **slic)
    video: Optional[AtomicVideoWriter] = None
    stage_keys = TARTS_STAGES if tarts else GEN_STAGES
    headers = ["frame", "name", "stamp", "width", "height", "segment_s"] + [f"{k}_s" for k in stage_keys] \
        + ["write_s", "traversable_fraction", "update"]
    # timings.csv is written a row per frame as the frames are done (hours of
    # frames keep no rows in memory), and renamed into place at the end.
    timings: Optional[CsvRowWriter] = None
    seg_times: List[float] = []
    files = 0

    def write_outputs(item: Tuple[Any, Any, Any, float, str, int]) -> None:
        """Everything a frame writes, on the writer thread (in frame order);
        ``seq`` counts the frames segmented (a live input's indices have
        gaps where frames were dropped)."""
        nonlocal video, timings, files
        fr, r, event, t_seg, upd, seq = item
        t1 = time.perf_counter()
        # A prototype update with its past view and footprint, to show.
        past_view = event is not None and event.past_image is not None and event.footprint is not None
        if tarts:
            score, stages = r.similarity, r.times
            cmap = colourize(r.similarity, 0.0, 1.0, "magma")
            box = ref_box if (seq == 0 and ref_box is not None) else None
        else:
            score, stages = r.log_ratio, r.timings
            cmap = colourize(r.probability, 0.0, 1.0, "viridis")
            box = r.safe_window
        figures = bool(args.figures) and seq % args.figures == 0
        to = _frame_files(out, fr.name, args, tarts, video_out, figures)
        write_image(to["mask"], r.mask)
        files += 1
        if "scores" in to:
            _save_npy(to["scores"], score)
            files += 1
        if "map" in to:
            write_image(to["map"], cmap)
            files += 1
        if not args.no_overlays:
            caption = f"{fr.name} {args.method}"
            ov = overlay(fr.image, r.mask, safe_window=box, caption=caption)
            if past_view:
                ov = inset(ov, event.past_image, event.footprint)
            if server is not None:
                server.publish(ov)
            if video_out:
                if video is None:
                    video = AtomicVideoWriter(run_files["video"], overlay_fps(src.kind, src.fps),
                                              (ov.shape[1], ov.shape[0]))
                # In real time where the stamps allow: repeats fill a live input's dropped frames.
                video.write(ov, fr.stamp if src.timed else None)
            else:
                write_image(to["overlay"], ov)
                files += 1
        if figures:
            if tarts:
                plots.save_figure(plots.similarity_figure(fr.image, r, f"TARTS, {fr.name}"), to["similarity"])
                files += 1
            else:
                plots.save_figure(plots.cue_histograms_figure(r), to["cues"])
                plots.save_figure(plots.posterior_figure(fr.image, r, f"Generative model, {fr.name}"),
                                  to["posterior"])
                files += 2
            if past_view:
                u = event.update
                plots.save_figure(plots.adaptation_figure(
                    fr.image, event.past_image, event.footprint,
                    f"Update at {fr.name}: footprint of the last {u.travelled:.1f} m seen from node {u.node}"),
                    to["adaptation"])
                files += 1
        if recorder is not None:
            recorder.log_frame(fr, r, args.method, event, T_base_camera=src.T_base_camera)
        t_write = time.perf_counter() - t1
        if timings is None:
            timings = CsvRowWriter(run_files["timings"], headers)
        timings.write([fr.index, fr.name, "" if fr.stamp is None else f"{fr.stamp:.6f}", fr.image.shape[1],
                       fr.image.shape[0], f"{t_seg:.6f}"] + [f"{float(stages.get(k, 0.0)):.6f}" for k in stage_keys]
                      + [f"{t_write:.6f}", float(r.mask.mean()), upd])
        seg_times.append(t_seg)

    # Frame i's outputs are written while frame i + 1 is segmented.
    writer: BackgroundWriter[Tuple[Any, Any, Any, float, str, int]] = BackgroundWriter(write_outputs)
    n_frames = 0
    t_run = time.perf_counter()
    ok = False
    # A live input ends at the first Ctrl-C (or stop signal): the run then
    # finishes as at the end of any input.
    ending = signals_end_input(src.stop) if src.kind == "live" else contextlib.nullcontext()
    server: Any = None
    try:
        server = open_server(args.serve, f"travrs segment: {src.description}, method {args.method}")
        if server is not None:
            # Listening on every network: the address to type on another machine is this one's.
            elsewhere = (f" (from another machine: http://{socket.gethostname()}:{server.port}/)"
                         if server.host in ("0.0.0.0", "") else "")
            if console.quiet or console.json:  # stdout is kept quiet or for the JSON; the address is still needed
                print(f"travrs segment: watch the overlays at {server.url}{elsewhere}", file=sys.stderr, flush=True)
            else:
                console.print(f"  watch the overlays at {server.url}{elsewhere}")
        with ending:
            for fr in console.progress(src, total=src.count, desc="segment"):
                if tarts and seg is None:
                    ref, about = reference, "--reference"
                    if ref is None:  # the first frame's own window: its errors are the frame's
                        ref, ref_box = reference_from_window(fr.image)
                        about = f"{fr.name} (the reference window of the first frame)"
                    seg = make_tarts(backbone, ref, args.n_segments, args.compactness, args.threshold, about=about)
                    if src.T_base_camera is not None and not args.no_adapt:
                        adaptation = Adaptation(seg, src.T_base_camera, args.robot_width, args.robot_length,
                                                keep_images=not args.no_overlays or rerun is not None)
                t0 = time.perf_counter()
                event = None
                try:
                    if adaptation is not None and fr.pose is not None:
                        r, event = adaptation.step(fr.image, fr.pose, camera=fr.camera, stamp=fr.stamp)
                    else:
                        r = seg.segment(fr.image)
                except (TypeError, ValueError) as e:
                    raise UsageError(f"{fr.name}: {e}") from None
                t_seg = time.perf_counter() - t0
                upd = ""
                if adaptation is not None:
                    log = adaptation.adapter.updates
                    upd = "applied" if event is not None else ("skipped" if log and log[-1].step == adaptation.adapter.steps - 1 else "")
                if n_frames == 0:  # once the first frame is segmented: a failure before leaves no folder
                    out.mkdir(parents=True, exist_ok=True)
                    for d in frame_dirs:
                        d.mkdir(exist_ok=True)
                    # A bag's header stamps count from the Unix epoch; a video's, or a live input's, from its start.
                    recorder = open_recording(rerun, "travrs segment", "epoch" if src.kind == "rosbag" else "relative")
                writer.put((fr, r, event, t_seg, upd, n_frames))
                n_frames += 1
        writer.close()
        ok = True
    finally:
        if not ok:
            # The frames segmented before the failure are still written in
            # full (unless writing is what failed); the error that stopped
            # the run is the one raised.
            try:
                writer.close()
            except BaseException:
                pass
            # Cut short again (Ctrl-C twice): the frame in hand is finished,
            # the rest dropped; nothing may write while the files are closed.
            writer.abort()
        # Each file is finished or deleted, whatever the one before raised (a
        # second Ctrl-C while the video is released): once one fails, those
        # after it are deleted too, and its error is raised after them.
        closing_error: Optional[BaseException] = None
        for closer in (video, timings, recorder):
            if closer is not None:
                try:
                    closer.close(ok and closing_error is None)
                except BaseException as e:
                    closing_error = closing_error or e
        if server is not None:
            server.close()
        if closing_error is not None and ok:
            raise closing_error
        if video is not None and ok:
            files += 1
    if n_frames == 0:
        raise UsageError(f"INPUT: {src.description} gave no frame" +
                         (f" ({len(src.skipped)} bag frames without a pose)" if src.skipped else ""))
    for w in src.warnings:
        print(f"travrs segment: warning: {w}", file=sys.stderr)
    summary: Dict[str, Any] = {
        "command": "segment",
        "method": args.method,
        "input": src.description,
        "frames": n_frames,
        "out": str(out),
        "median_segment_ms": 1e3 * float(np.median(seg_times)),
        "wall_s": time.perf_counter() - t_run,
        "skipped": [{"index": s.index, "stamp": s.stamp, "reason": s.reason} for s in src.skipped],
        "warnings": list(src.warnings),
        # What ended a live input (SIGINT, SIGTERM, ...); None when the input ended by itself.
        "ended_by": src.stopped,
        # Frames a live input delivered, those dropped for a newer one included (None for other inputs).
        "received": src.received,
        "options": {k: v for k, v in vars(args).items() if k not in ("func",) and not callable(v)},
    }
    if adaptation is not None:
        ad = adaptation.adapter  # counted over the whole run; the reasons from the log it keeps
        summary["updates"] = {"due": ad.logged, "applied": ad.applied_count,
                              "reasons": sorted({u.reason for u in ad.updates if not u.applied})}
    if args.rerun:
        summary["rerun"] = args.rerun
    if server is not None:
        summary["served"] = {"url": server.url, "frames": server.published}
    if video is not None:
        # Its frames: one per frame segmented, and the repeats that keep it in real time.
        summary["video"] = {"path": str(video.path), "fps": video.fps, "frames": video.frames,
                            "repeats": video.repeats}
    write_json(run_files["run"], summary)
    files += 2
    console.print(f"{n_frames} frames, median {summary['median_segment_ms']:.1f} ms per frame "
                  f"(segmentation{' + adaptation' if adaptation else ''}); {files} files in {out}/")
    console.print("  masks/ (255 = traversable)" + ("" if args.no_scores else ", scores/ (.npy)")
                  + ("" if args.no_maps else ", maps/")
                  + ("" if args.no_overlays else (", overlay.mp4" if video_out else ", overlays/"))
                  + ", timings.csv, run.json" + (f"; rerun recording {args.rerun}" if args.rerun else ""))
    if "updates" in summary:
        u = summary["updates"]
        console.print(f"  online adaptation: {u['applied']} of {u['due']} due updates applied")
    if src.skipped:
        console.print(f"  {len(src.skipped)} bag frames skipped (no pose): {src.skipped[0].reason}")
    if src.received is not None:
        console.print(f"  live input: {n_frames} of the {src.received} frames received segmented"
                      + ("" if args.every_frame else " (the newest each time; --every-frame for all)")
                      + (f"; ended by {src.stopped}" if src.stopped is not None else ""))
    console.emit_json(summary)
    return 0
