"""Benchmark of the generative traversability pipeline (travrs.GenerativeSegmenter).

Per frame: superpixels / descriptors / cues / EM / total, at 160×120 (the
paper's size) and 640×480, single-image mode, timed side by side with
``skimage.segmentation.felzenszwalb`` alone on the same frame (the task's
target: the whole pipeline at 160×120 in at most a tenth of that), in
alternating blocks of calls; then video (temporal) mode over the corridor
sequence, decoded first, against single-image mode on the same frames.
Medians, in one process; never a test.

    python benches/bench_generative.py [--repeat 10] [--frames 2476] [--video-repeat 3]

The paper's figures, for comparison: 80–150 ms per image to convergence
(3–5 iterations), 30–50 ms per video frame (2011 hardware).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from skimage.segmentation import felzenszwalb

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import data_dir, print_table  # noqa: E402

import travrs  # noqa: E402

STAGES = ("superpixels", "descriptors", "cues", "em", "paint", "total")


def decode(path: Path, limit: int) -> list:
    cap = cv2.VideoCapture(str(path))
    frames = []
    while len(frames) < limit:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(np.ascontiguousarray(cv2.cvtColor(f, cv2.COLOR_BGR2RGB)))
    cap.release()
    return frames


def single_image(frames160: list, blocks: int) -> None:
    """Blocks alternate: the 20 frames through travrs (wall time of each
    call and its stage timings), then the same frames through scikit-image's
    Felzenszwalb; the ratio is taken per block (robust to load drifts on a
    shared machine) and its median reported."""
    print("\n## Single image (fitted to convergence, at most 10 EM iterations)\n")
    rows = []
    for size in [(160, 120), (640, 480)]:
        frames = frames160 if size == (160, 120) else [cv2.resize(f, size, interpolation=cv2.INTER_LINEAR) for f in frames160]
        seg = travrs.GenerativeSegmenter()
        for f in frames[:3]:
            seg.segment(f)
            felzenszwalb(f, scale=100, sigma=0.5, min_size=100)
        st = {k: [] for k in STAGES}
        wall, sk, ratios, its = [], [], [], []
        for _ in range(blocks):
            w_b, s_b = [], []
            for f in frames:
                t = time.perf_counter()
                r = seg.segment(f)
                w_b.append(time.perf_counter() - t)
                for k in STAGES:
                    st[k].append(r.timings[k])
                its.append(r.params["iterations"])
            for f in frames:
                t = time.perf_counter()
                felzenszwalb(f, scale=100, sigma=0.5, min_size=100)
                s_b.append(time.perf_counter() - t)
            wall += w_b
            sk += s_b
            ratios.append(statistics.median(s_b) / statistics.median(w_b))
        med = {k: statistics.median(v) for k, v in st.items()}
        rows.append(
            [f"{size[0]}×{size[1]}"]
            + [f"{1e3 * med[k]:.3f}" for k in ("superpixels", "descriptors", "cues", "em", "paint")]
            + [f"{1e3 * statistics.median(wall):.3f}", f"{1e3 * statistics.median(sk):.2f}", f"{statistics.median(ratios):.1f}×", f"{statistics.median(its):g}"]
        )
    print_table(
        ["frame", "superpixels ms", "descriptors ms", "cues ms", "EM ms", "paint ms", "total ms (one call, wall)", "skimage FH alone ms", "skimage FH / travrs", "EM iterations"],
        rows,
    )


def video(frames: list, repeat: int) -> None:
    print(f"\n## Corridor video, {len(frames)} frames of 160×120, decoded first ({travrs.get_num_threads()} threads)\n")
    rows = []
    modes = [
        ("temporal (1 EM step per frame), segment per frame", dict(temporal=True), False),
        ("temporal, segment_sequence (frames in parallel, EM in order)", dict(temporal=True), True),
        ("single image (every frame to convergence)", {}, False),
    ]
    for name, kw, sequence in modes:
        fps, st = [], {k: [] for k in STAGES}
        for _ in range(repeat):
            seg = travrs.GenerativeSegmenter(**kw)
            t0 = time.perf_counter()
            if sequence:
                results = seg.segment_sequence(frames)
            else:
                results = (seg.segment(f) for f in frames)
            for r in results:
                for k in STAGES:
                    st[k].append(r.timings[k])
            fps.append(len(frames) / (time.perf_counter() - t0))
        med = {k: statistics.median(v) for k, v in st.items()}
        rows.append(
            [name]
            + [f"{1e3 * med[k]:.3f}" for k in ("superpixels", "descriptors", "cues", "em", "paint")]
            + [f"{1e3 * med['total']:.3f}", f"{statistics.median(fps):.0f}"]
        )
    print_table(
        ["mode", "superpixels ms", "descriptors ms", "cues ms", "EM ms", "paint ms", "work per frame ms (median)", "frames/s over the run"],
        rows,
    )
    print("\n'work per frame' is the frame's own stage times; segment_sequence overlaps frames on the threads.")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=10, help="blocks of the single-image comparison")
    ap.add_argument("--frames", type=int, default=2476)
    ap.add_argument("--video-repeat", type=int, default=3)
    args = ap.parse_args()
    d = data_dir()
    if d is None:
        sys.exit("evaluation data not found: set TRAVRS_DATA")
    frames = decode(d / "corridor-video" / "corridor_160x120.avi", args.frames)
    print(f"travrs {travrs.__version__}, {travrs.get_num_threads()} threads")
    single_image(frames[:: max(1, len(frames) // 20)][:20], args.repeat)
    video(frames, args.video_repeat)
    print("\nPaper (2011): 80–150 ms per image to convergence (3–5 iterations); 30–50 ms per video frame.")


if __name__ == "__main__":
    main()
