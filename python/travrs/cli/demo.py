"""``travrs demo``: both methods on the built-in synthetic drive, scored
against its exact ground truth, with overlays and plots."""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from typing import Any, Dict, List

import numpy as np

from ._common import (AtomicVideoWriter, Console, UsageError, add_common_options, check_outputs, check_recording,
                      open_recording, output_dir)
from ._pipelines import Adaptation, make_backbone, make_tarts

#: The methods of the demo, in the table's order.
METHODS = ("generative", "TARTS- (fixed prototype)", "TARTS (online adaptation)")
_SHORT = {"generative": "generative", "TARTS- (fixed prototype)": "tarts_fixed", "TARTS (online adaptation)": "tarts_adapted"}
ROC_STRIDE = 4  # the ROC pools every 4th pixel of every 4th row


# The longest drive: 10 km at 0.1 m a frame (the scene is built for the whole drive at once).
MAX_FRAMES = 100_000

#: The files of plots/, by what they show.
PLOTS = {"cues": "generative_cues.png", "posterior": "generative_posterior.png",
         "fixed": "tarts_fixed_similarity.png", "adapted": "tarts_adapted_similarity.png", "roc": "roc.png",
         "iou": "iou_per_frame.png", "adaptation": "adaptation.png"}


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "demo",
        help="run both methods on a built-in synthetic drive and score them (no downloads)",
        description="Renders the built-in synthetic drive (travrs.synth: a winding road that turns from asphalt "
        "to gravel, obstacles, exact ground truth), runs the generative model and TARTS (weights-free "
        "HandcraftedBackbone, or --model) with and without online adaptation, and writes a metrics table, "
        "overlays and plots.",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default ./travrs-demo)")
    p.add_argument("--model", default=None, metavar="ONNX", help="a DINO ViT in ONNX for TARTS (default: HandcraftedBackbone)")
    p.add_argument("--frames", type=int, default=160, help="frames to drive, 0.1 m apart (default 160: 16 m)")
    p.add_argument("--size", default="320x240", metavar="WxH", help="frame size (default 320x240)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (obstacles, textures; default 0)")
    p.add_argument("--no-plots", action="store_true", help="write the metrics and overlays only")
    p.add_argument("--no-video", action="store_true", help="no overlay video")
    p.add_argument("--rerun", default=None, metavar="FILE.rrd",
                   help="also record the adapted TARTS run (frames, masks, poses, footprints) for the rerun viewer "
                   "(pip install travrs[rerun])")
    add_common_options(p)
    p.set_defaults(func=run, command="demo")


def parse_size(text: str, option: str = "--size") -> tuple:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"{option}: expected WIDTHxHEIGHT such as 320x240, got {text!r}") from None
    if w < 32 or h < 32 or w > 4096 or h > 4096:
        raise UsageError(f"{option}: expected each side in [32, 4096], got {text!r}")
    return w, h


def run(args: argparse.Namespace, console: Console) -> int:
    videos: List[AtomicVideoWriter] = []
    try:
        return _run(args, console, videos)
    except BaseException:
        # The overlay video is renamed into place only when the whole run,
        # tables and plots included, ends without error.
        for v in videos:
            v.close(False)
        raise


def _run(args: argparse.Namespace, console: Console, videos: List["AtomicVideoWriter"]) -> int:
    from .. import GenerativeSegmenter, metrics, synth
    from ..report import format_table, write_csv, write_json

    w, h = parse_size(args.size)
    if not 10 <= args.frames <= MAX_FRAMES:
        raise UsageError(f"--frames: expected an integer in [10, {MAX_FRAMES}], got {args.frames}")
    if not 0 <= args.seed < 2**32:
        raise UsageError(f"--seed: expected an integer in [0, 2**32), got {args.seed}")
    out = output_dir(args.out, "travrs-demo")
    backbone = make_backbone(args.model)
    n = int(args.frames)
    shows = sorted({int(round(v)) for v in np.linspace(0, n - 1, 6)})  # the frames written as overlays/*.png
    files_of = _files(out, shows, args)
    inputs = [Path(args.model)] if args.model else []
    # Every path the run will write, checked before it writes any.
    check_outputs("--out", list(files_of.values()), inputs=inputs)
    rerun = check_recording(args.rerun, inputs)  # the file is made with the output folder
    step = 0.1
    length = (n - 1) * step
    # The change of terrain a fifth of the way in, so that most of the drive is on the new surface.
    t0 = max(1.0, 0.2 * length)
    transition = (t0, t0 + 3.0)
    scene = synth.default_scene(args.seed, length=length + 12.0, transition=transition)
    seq = synth.default_sequence(n, width=w, height=h, step=step, scene=scene)
    ref = seq.reference_image()
    gen = GenerativeSegmenter()
    fixed = make_tarts(backbone, ref, 400, 30.0, "valley")
    adapted = make_tarts(backbone, ref, 400, 30.0, "valley")
    adaptation = Adaptation(adapted, seq.T_base_camera, 0.5, 0.0, camera=seq.camera)

    console.print(
        f"travrs demo: a robot drives {length:.0f} m on a synthetic road that turns from asphalt to gravel "
        f"at {transition[0]:.0f}–{transition[1]:.0f} m ({n} frames of {w}×{h}, 10 fps, exact ground truth)"
    )
    console.print(f"  TARTS backbone: {backbone!r}; reference: a top-down 64×64 patch of the asphalt at the start")
    out.mkdir(parents=True, exist_ok=True)
    (out / "overlays").mkdir(exist_ok=True)
    recorder = open_recording(rerun, "travrs demo")
    per_frame: Dict[str, List[Any]] = {m: [] for m in METHODS}
    times: Dict[str, List[float]] = {m: [] for m in METHODS}
    roc_s: Dict[str, List[np.ndarray]] = {m: [] for m in METHODS}
    roc_p: List[np.ndarray] = []
    roc_v: List[np.ndarray] = []
    keep: Dict[str, Any] = {}
    events = []
    video = None
    files: List[Path] = []
    render_t = 0.0
    ok = False
    try:
        for i in console.progress(range(n), total=n, desc="demo"):
            tr = time.perf_counter()
            f: Any = seq[i]
            render_t += time.perf_counter() - tr
            valid = f.labels != synth.INVALID
            t = time.perf_counter()
            rg = gen.segment(f.image)
            times["generative"].append(time.perf_counter() - t)
            t = time.perf_counter()
            rf = fixed.segment(f.image)
            times["TARTS- (fixed prototype)"].append(time.perf_counter() - t)
            t = time.perf_counter()
            ra, ev = adaptation.step(f.image, f.pose, stamp=f.stamp)
            times["TARTS (online adaptation)"].append(time.perf_counter() - t)
            if ev is not None:
                events.append((i, ev, f.image))
            if recorder is not None:
                recorder.log_frame(f, ra, "tarts", ev, T_base_camera=seq.T_base_camera)
            results = dict(zip(METHODS, (rg, rf, ra)))
            scores = dict(zip(METHODS, (rg.log_ratio, rf.similarity, ra.similarity)))
            sub = (slice(None, None, ROC_STRIDE), slice(None, None, ROC_STRIDE))
            roc_p.append(f.mask[sub])
            roc_v.append(valid[sub])
            for m, r in results.items():
                per_frame[m].append(metrics.binary_scores(r.mask, f.mask, valid))
                roc_s[m].append(scores[m][sub].astype(np.float32))
            if i == shows[len(shows) // 2]:
                keep["frame"] = f
                keep.update(results)
            if i in shows or not args.no_video:
                panel = _panel(f, rg, rf, ra, ev, per_frame, i)
                if i in shows:
                    files.append(_write_image(files_of[f"overlay {i}"], panel))
                if not args.no_video:
                    if video is None:
                        try:
                            video = AtomicVideoWriter(files_of["video"], 10.0, (panel.shape[1], panel.shape[0]))
                            videos.append(video)
                        except RuntimeError as e:
                            console.print(f"  (no overlay video: {e})")
                            args.no_video = True
                    if video is not None:
                        video.write(panel)
        ok = True
    finally:
        if recorder is not None:
            recorder.close(ok)
            if ok:
                files.append(recorder.path)

    # ---- the table
    half = n // 2
    summary: Dict[str, Dict[str, Any]] = {}
    rows = []
    for m in METHODS:
        s = metrics.summarize(per_frame[m])
        s2 = metrics.summarize(per_frame[m][half:])
        ms = 1e3 * statistics.median(times[m][1:] or times[m])
        summary[m] = {"all_frames": s, "second_half": s2, "ms_per_frame": ms}
        pct = [100 * s[k]["mean"] for k in ("precision", "recall", "f_score", "iou")] + \
            [100 * s["iou"]["std"], 100 * s["accuracy"]["mean"], 100 * s2["iou"]["mean"]]
        rows.append([m] + [f"{v:.1f}" for v in pct] + [f"{ms:.1f}"])
    headers = ["method", "P %", "R %", "F %", "IoU %", "IoU sd", "acc %", "IoU % (2nd half)", "ms/frame"]
    table = format_table(headers, rows)
    notes = (
        f"{n} synthetic frames of {w}×{h}, scored per frame against the exact traversable mask (road not "
        f"occluded), mean over frames; 2nd half: frames {half}–{n - 1} (from {half * step:.1f} m driven; the road turns to gravel "
        f"over {transition[0]:.1f}–{transition[1]:.1f} m). ms/frame: median segmentation "
        f"time on this machine ({_threads()} threads; rendering not included). Online adaptation: "
        f"{adaptation.adapter.applied_count} prototype updates applied of {adaptation.adapter.logged} due (every 0.5 m)."
    )
    files.append(_write_text(files_of["metrics.md"], "# travrs demo\n\n" + table + "\n\n" + notes + "\n"))
    files.append(write_csv(files_of["metrics.csv"], ["method"] + [f"{k}_{a}" for k in metrics.MEASURES for a in ("mean", "std")]
                           + ["iou_second_half_mean", "ms_per_frame"],
                           [[m] + [summary[m]["all_frames"][k][a] for k in metrics.MEASURES for a in ("mean", "std")]
                            + [summary[m]["second_half"]["iou"]["mean"], summary[m]["ms_per_frame"]] for m in METHODS]))
    pf_rows = [[i, _SHORT[m]] + [getattr(per_frame[m][i], k) for k in metrics.MEASURES] for i in range(n) for m in METHODS]
    files.append(write_csv(files_of["per_frame.csv"], ["frame", "method"] + list(metrics.MEASURES), pf_rows))

    # ---- plots
    roc = {}
    for m in METHODS:
        roc[m] = metrics.roc_curve(roc_s[m], roc_p, roc_v)
    if not args.no_plots:
        files += _plots(out, keep, roc, per_frame, events, transition, step, seq)
    record: Dict[str, Any] = {
        "command": "demo",
        "frames": n,
        "size": [w, h],
        "transition_m": list(transition),
        "backbone": repr(backbone),
        "methods": summary,
        "roc_auc": {m: roc[m].auc for m in METHODS},
        "updates_applied": adaptation.adapter.applied_count,
        "updates_due": adaptation.adapter.logged,
        "render_seconds": render_t,
        "files": [str(p) for p in files],
    }
    if video is not None:
        record["files"].append(str(video.path))
    files.append(write_json(files_of["metrics.json"], record))
    record["files"].append(str(files_of["metrics.json"]))
    if video is not None:  # last: the run has succeeded
        video.close(True)
        files.append(video.path)
    console.print()
    console.print(table)
    console.print()
    console.print(notes)
    console.print("ROC AUC (pixels pooled over frames): " + ", ".join(f"{m} {roc[m].auc:.3f}" for m in METHODS))
    console.print(f"\nWrote {len(files)} files to {out}/: metrics.md/.csv/.json, per_frame.csv, "
                  f"overlays/ (green: traversable, red: missed road)" + ("" if args.no_video else ", overlays.mp4")
                  + ("" if args.no_plots else ", plots/"))
    console.emit_json(record)
    return 0


def _files(out: Path, shows: List[int], args: argparse.Namespace) -> Dict[str, Path]:
    """Every file the demo writes, by kind (the writes and the up-front
    check both take them from here); the rerun recording aside."""
    f = {k: out / k for k in ("metrics.md", "metrics.csv", "per_frame.csv", "metrics.json")}
    f.update({f"overlay {i}": out / "overlays" / f"frame_{i:04d}.png" for i in shows})
    if not args.no_video:
        f["video"] = out / "overlays.mp4"
    if not args.no_plots:
        f.update({f"plot {k}": out / "plots" / name for k, name in PLOTS.items()})
    return f


def _threads() -> int:
    from .. import get_num_threads

    return get_num_threads()


def _write_image(path: Path, img: np.ndarray) -> Path:
    from ..io import write_image

    return write_image(path, img)


def _write_text(path: Path, text: str) -> Path:
    from ..io import write_text_atomic

    return write_text_atomic(path, text)


def _panel(f: Any, rg: Any, rf: Any, ra: Any, ev: Any, per_frame: Dict[str, List[Any]], i: int) -> np.ndarray:
    """Ground truth | generative | TARTS- | TARTS, captioned with the IoU."""
    from ..plots import inset, overlay, side_by_side

    def cap(name: str, m: str) -> str:
        return f"{name}  IoU {100 * per_frame[m][i].iou:.0f}%"

    ims = [
        overlay(f.image, f.mask, caption=f"ground truth  frame {i}  x = {f.pose[0]:.1f} m"),
        overlay(f.image, rg.mask, safe_window=rg.safe_window, truth=f.mask, caption=cap("generative", METHODS[0])),
        overlay(f.image, rf.mask, truth=f.mask, caption=cap("TARTS-", METHODS[1])),
        overlay(f.image, ra.mask, truth=f.mask, caption=cap("TARTS", METHODS[2])),
    ]
    if ev is not None and ev.past_image is not None and ev.footprint is not None:
        ims[3] = inset(ims[3], ev.past_image, ev.footprint)
    return side_by_side(ims)


def _plots(out: Path, keep: Dict[str, Any], roc: Dict[str, Any],
           per_frame: Dict[str, List[Any]], events: List[Any], transition: tuple, step: float, seq: Any) -> List[Path]:
    from .. import plots

    d = out / "plots"
    files = []
    f = keep["frame"]
    tag = f"frame {f.index}"
    files.append(plots.save_figure(plots.cue_histograms_figure(keep["generative"]), d / PLOTS["cues"]))
    files.append(plots.save_figure(plots.posterior_figure(f.image, keep["generative"], f"Generative model, {tag}"),
                                   d / PLOTS["posterior"]))
    files.append(plots.save_figure(plots.similarity_figure(f.image, keep[METHODS[1]], f"TARTS-, fixed prototype, {tag}"),
                                   d / PLOTS["fixed"]))
    files.append(plots.save_figure(plots.similarity_figure(f.image, keep[METHODS[2]], f"TARTS, online adaptation, {tag}"),
                                   d / PLOTS["adapted"]))
    op = {}
    for m in METHODS:
        tot = per_frame[m][0]
        for s in per_frame[m][1:]:
            tot = tot + s
        op[m] = (tot.fp / max(1, tot.fp + tot.tn), tot.tp / max(1, tot.tp + tot.fn))
    files.append(plots.save_figure(
        plots.roc_figure(roc, op, "ROC over the drive (dots: each method's own decision)"), d / PLOTS["roc"]))
    xs = [float(seq.poses[i][0]) for i in range(len(per_frame[METHODS[0]]))]
    series = {m: [s.iou for s in per_frame[m]] for m in METHODS}
    files.append(plots.save_figure(
        plots.series_figure(series, "IoU", "IoU per frame along the drive", x=xs, xlabel="robot x (m)",
                            spans=[(transition[0], transition[1], "asphalt → gravel")]), d / PLOTS["iou"]))
    if events:
        # the first update after the change of terrain is behind the robot, else the last one
        later = [e for e in events if seq.poses[e[0]][0] > transition[1] + 1.0 and e[1].past_image is not None]
        cand = later or [e for e in events if e[1].past_image is not None]
        if cand:
            i, ev, img = cand[0]
            u = ev.update
            cap = (f"Update at frame {i}: footprint of the last {u.travelled:.1f} m seen from node {u.node} "
                   f"(visible {100 * u.visible_fraction:.0f}%, {u.patches} patches, prototype change {u.change:.3g})")
            files.append(plots.save_figure(plots.adaptation_figure(img, ev.past_image, ev.footprint, cap),
                                           d / PLOTS["adaptation"]))
    return files
