"""TARTS benchmarks: accuracy (mean over images of precision, recall,
F-score, IoU with its standard deviation, pixel accuracy; percent) of each threshold and alignment choice (the
paper's Tables 3-4, on YCOR and CamVid with HandcraftedBackbone), single vs
several prototypes, and per-stage timings at 640x480 beside fast-slic.

    .venv/bin/python benches/bench_tarts.py accuracy [--out bench-out/tarts_accuracy.md]
    .venv/bin/python benches/bench_tarts.py timing   [--repeat 30]

Reference images are taken from another frame than the one evaluated: the
previous frame in sorted order (the next one for the first frame). The crop
is the largest axis-aligned rectangle lying entirely inside that frame's
traversable ground truth (trail / road), both sides at least one patch: TARTS
§3.3 assumes the whole reference depicts the target terrain, so the crop may
hold nothing else, and the largest one gives the most patches to average.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
# fast-slic runs on OpenMP, whose idle threads by default spin for a while
# after each call and steal the cores from whatever runs next (here travrs'
# rayon threads, in the interleaved timing). Passive waiting makes the
# side-by-side fair (it also speeds fast-slic up on a loaded machine). Must be
# set before the OpenMP runtime loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from common import data_dir, interleaved_times, print_table  # noqa: E402

import travrs  # noqa: E402
from travrs import _core, metrics  # noqa: E402
from travrs.datasets import load_labelled  # noqa: E402
from travrs.prototype import ALIGNMENTS, THRESHOLDS  # noqa: E402

PATCH = 16
K, COMPACTNESS = 400, 30.0


def largest_rectangle(mask: np.ndarray, min_side: int) -> Optional[Tuple[int, int, int, int]]:
    """(y0, y1, x0, x1) of the largest-area rectangle of True pixels whose
    sides are both >= min_side (histogram-stack method, row by row)."""
    H, W = mask.shape
    heights = np.zeros(W, int)
    best, best_area = None, 0
    for y in range(H):
        heights = np.where(mask[y], heights + 1, 0)
        stack: List[int] = []
        for x in range(W + 1):
            hx = heights[x] if x < W else 0
            while stack and heights[stack[-1]] >= hx:
                top = stack.pop()
                h = heights[top]
                left = stack[-1] + 1 if stack else 0
                width = x - left
                hh = h
                if hh >= min_side and width >= min_side and hh * width > best_area:
                    best_area = hh * width
                    best = (y - hh + 1, y + 1, left, x)
            stack.append(x)
    return best


def superpixels(image: np.ndarray) -> Tuple[np.ndarray, str]:
    if hasattr(_core, "slic"):
        return _core.slic(image, K, COMPACTNESS), "travrs.slic"
    from fast_slic.avx2 import SlicAvx2

    return SlicAvx2(num_components=K, compactness=COMPACTNESS).iterate(np.ascontiguousarray(image)).astype(np.int32), "fast_slic"


def accuracy(out: Optional[Path]) -> None:
    root = data_dir()
    if root is None:
        sys.exit("evaluation data not found: set TRAVRS_DATA")
    backbone = travrs.HandcraftedBackbone(PATCH)
    lines: List[str] = []

    def emit(s: str = "") -> None:
        print(s)
        lines.append(s)

    for folder, protocol in (("ycor", "ycor-trail"), ("camvid", "camvid-road")):
        frames = list(load_labelled(root / folder, protocol))
        feats = [backbone(f.image) for f in frames]
        labels = []
        for f in frames:
            lab, sp_name = superpixels(f.image)
            labels.append(lab)
        refs = []
        boxes = [largest_rectangle(f.positive & f.valid, PATCH) for f in frames]
        fallbacks = 0
        for i in range(len(frames)):
            # the previous frame; if it has no trail/road rectangle of one patch,
            # the nearest other frame that has one (next, two back, two ahead, ...)
            order = [j for d in range(1, len(frames)) for j in (i - d, i + d) if 0 <= j < len(frames)]
            if i == 0:
                order = [1] + order[1:]
            j = next((j for j in order if boxes[j] is not None), None)
            if j is None:
                raise SystemExit(f"{folder}: no frame has a traversable rectangle of {PATCH}x{PATCH} px")
            fallbacks += j != (i - 1 if i > 0 else 1)
            y0, y1, x0, x1 = boxes[j]
            refs.append((frames[j].name, boxes[j], frames[j].image[y0:y1, x0:x1]))
        ref_feats = [backbone(r[2]) for r in refs]
        sizes = [(b[1] - b[0]) * (b[3] - b[2]) for _, b, _ in refs]
        emit(f"## {folder} ({protocol}): {len(frames)} frames, {frames[0].image.shape[1]}x{frames[0].image.shape[0]}, "
             f"HandcraftedBackbone(patch {PATCH}), {sp_name} K={K} compactness={COMPACTNESS:g}")
        emit(f"reference: largest rectangle inside the previous frame's positives; median crop "
             f"{int(np.median(sizes))} px (~{int(np.median(sizes)) // PATCH**2} patches), min {min(sizes)} px; "
             f"{fallbacks} frame(s) took the nearest other frame (previous one had no such rectangle)")
        emit("")

        def run(n_prototypes: int, alignment: str, threshold: str, weighting: str = "superpixel") -> Dict[str, float]:
            scores = []
            for i, f in enumerate(frames):
                P = _core.reference_prototypes([ref_feats[i]], n_prototypes)
                r = _core.match_superpixels(labels[i], feats[i], P, alignment, 0.85, threshold, weighting)
                scores.append(metrics.binary_scores(r["mask"], f.positive, f.valid))
            s = metrics.summarize(scores)
            out = {k: 100 * s[k]["mean"] for k in ("precision", "recall", "f_score", "iou", "accuracy")}
            out["iou_sd"] = 100 * s["iou"]["std"]
            return out

        emit("### Thresholds (Table 3), alignment = coverage, one prototype")
        rows = []
        for t in THRESHOLDS:
            m = run(1, "coverage", t)
            rows.append([t] + cols(m))
        m = run(1, "coverage", "valley", "pixel")
        rows.append(["valley, pixel-weighted"] + cols(m))
        table(emit, ["threshold"] + HEAD, rows)
        emit("### Alignment (Table 4), threshold = valley, one prototype")
        rows = []
        for a in ALIGNMENTS:
            m = run(1, a, "valley")
            rows.append([a] + cols(m))
        table(emit, ["alignment"] + HEAD, rows)
        emit("### Single vs several prototypes (k-means), coverage + valley")
        rows = []
        for k in (1, 2, 3, 5):
            m = run(k, "coverage", "valley")
            rows.append([k] + cols(m))
        table(emit, ["prototypes"] + HEAD, rows)
    if out is not None:
        from travrs.io import write_text_atomic

        write_text_atomic(out, "\n".join(lines) + "\n")


HEAD = ["P", "R", "F", "IoU", "IoU sd", "Acc"]


def cols(m: Dict[str, float]) -> List[float]:
    return [m["precision"], m["recall"], m["f_score"], m["iou"], m["iou_sd"], m["accuracy"]]


def table(emit, headers, rows) -> None:
    import io

    buf = io.StringIO()
    print_table(headers, [[r[0]] + [f"{v:.1f}" for v in r[1:]] for r in rows], file=buf)
    for line in buf.getvalue().rstrip("\n").split("\n"):
        emit(line)
    emit("")


def timing(repeat: int, threads: int = 0) -> None:
    import cv2
    from fast_slic.avx2 import SlicAvx2

    from travrs.io import read_image

    root = data_dir()
    src = sorted((root / "ycor").glob("*.jpg"))[1] if root else None
    img = cv2.resize(read_image(src), (640, 480), interpolation=cv2.INTER_AREA) if src else np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    img = np.ascontiguousarray(img)
    rng = np.random.default_rng(0)
    feats = rng.standard_normal((30, 40, 384)).astype(np.float32)
    feats[15:] += 1.0
    proto = feats[20:].reshape(-1, 384).mean(0)
    fused = getattr(_core, "segment_frame", None)
    nt = threads if threads > 0 else -1
    lab_fast = SlicAvx2(num_components=K, compactness=COMPACTNESS, num_threads=nt).iterate(img).astype(np.int32)

    def fast_slic() -> None:
        SlicAvx2(num_components=K, compactness=COMPACTNESS, num_threads=nt).iterate(img)

    stage_runs: List[Dict[str, float]] = []
    if fused is not None:
        def ours() -> None:
            stage_runs.append(fused(img, feats, proto, K, COMPACTNESS)["times"])
        label = "travrs after the backbone (SLIC + matching, one call)"
    else:
        def ours() -> None:
            stage_runs.append(_core.match_superpixels(lab_fast, feats, proto)["times"])
        label = "travrs matching only (travrs.slic not in this build; fast-slic labels)"
    t_fast, t_ours = interleaved_times([fast_slic, ours], repeat=repeat)
    print(f"640x480, K={K}, grid 40x30, D=384, {travrs.get_num_threads()} travrs threads, fast-slic "
          f"num_threads={nt}, median of {repeat}, interleaved")
    rows = [["fast-slic AVX2 SLIC alone", 1e3 * t_fast, 1.0], [label, 1e3 * t_ours, t_ours / t_fast]]
    print_table(["what", "ms", "ratio to fast-slic"], rows)
    print()
    keys = ["slic", "alignment", "similarity", "threshold", "paint"]
    med = {k: 1e3 * float(np.median([s[k] for s in stage_runs])) for k in keys}
    print_table(["stage", "ms (median, inside the Rust call)"], [[k, med[k]] for k in keys] + [["sum", sum(med.values())]])
    print()
    # backbones
    import tempfile

    rows = []
    hb = travrs.HandcraftedBackbone(PATCH)
    rows.append(["HandcraftedBackbone (Rust, D=25)", 1e3 * interleaved_times([lambda: hb(img)], repeat=max(5, repeat // 3))[0]])
    try:
        import onnx_models as om

        with tempfile.TemporaryDirectory() as d:
            path = om.vit_model(Path(d) / "vit.onnx", dim=384, blocks=2)
            ob = travrs.OnnxBackbone(path)
            rows.append(["OnnxBackbone, test ViT (D=384, 2 blocks, 1 head), CPU", 1e3 * interleaved_times([lambda: ob(img)], repeat=5, warmup=1)[0]])
    except ImportError as e:
        rows.append([f"OnnxBackbone: skipped ({e})", float("nan")])
    print_table(["backbone at 640x480 -> 40x30", "ms per frame"], rows)
    print()
    print("Paper, Table 5 (Jetson Orin NX, TensorRT INT8/FP16 DINOv3 ViT-S/16; ms):")
    print_table(
        ["resolution", "stage 1 (SLIC + backbone)", "stage 2 (matching)", "stage 3 (refinement)", "total (FPS)"],
        [["288x288", "25.16", "6.15", "8.22", "41.52 (24.1)"], ["320x320", "30.23", "6.73", "7.62", "44.57 (22.4)"],
         ["352x352", "28.60", "7.73", "8.50", "44.83 (22.3)"], ["384x384", "33.30", "7.58", "9.10", "49.97 (20.0)"],
         ["416x416", "36.42", "7.85", "8.87", "53.14 (18.8)"], ["448x448", "39.88", "8.10", "9.01", "57.00 (17.5)"],
         ["480x480", "40.17", "8.40", "8.95", "57.53 (17.4)"]],
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    a = sub.add_parser("accuracy")
    a.add_argument("--out", type=Path, default=None)
    t = sub.add_parser("timing")
    t.add_argument("--repeat", type=int, default=30)
    t.add_argument("--threads", type=int, default=0, help="travrs threads (0: one per core)")
    args = ap.parse_args()
    if getattr(args, "threads", 0):
        travrs.set_num_threads(args.threads)
    if args.what == "accuracy":
        accuracy(args.out)
    else:
        timing(args.repeat, args.threads)


if __name__ == "__main__":
    main()
