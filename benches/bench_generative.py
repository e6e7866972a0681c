"""Benchmark of the generative traversability pipeline (travrs.GenerativeSegmenter).

Per frame: superpixels / descriptors / cues / EM / total, at 160×120 (the
paper's size) and 640×480, single-image mode, timed side by side with
``skimage.segmentation.felzenszwalb`` alone on the same frame (the task's
target: the whole pipeline at 160×120 in at most a tenth of that), in
alternating blocks of calls; then video (temporal) mode over the corridor
sequence, decoded first, against single-image mode on the same frames.
Medians, in one process; never a test.

    python benches/bench_generative.py [--repeat 30] [--frames 2476]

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


def block_times(fns, blocks: int, per_block: int = 5) -> list:
    """Median seconds per call of each function, alternating by blocks of
    calls (not call by call), so that thread-pool workers still spinning
    after one library's call do not land in the other's timings."""
    times = [[] for _ in fns]
    for _ in range(blocks):
        for i, f in enumerate(fns):
            f()
            for _ in range(per_block):
                t = time.perf_counter()
                f()
                times[i].append(time.perf_counter() - t)
    return [statistics.median(t) for t in times]


def stage_medians(seg: travrs.GenerativeSegmenter, frames: list, repeat: int) -> dict:
    """Median per-stage seconds over `repeat` passes of `frames`."""
    t = {k: [] for k in STAGES}
    for _ in range(repeat):
        for f in frames:
            r = seg.segment(f)
            for k in STAGES:
                t[k].append(r.timings[k])
    return {k: statistics.median(v) for k, v in t.items()}


def single_image(frames160: list, repeat: int) -> None:
    print("\n## Single image (fitted to convergence, at most 10 EM iterations)\n")
    rows = []
    for size in [(160, 120), (640, 480)]:
        frames = frames160 if size == (160, 120) else [cv2.resize(f, size, interpolation=cv2.INTER_LINEAR) for f in frames160]
        seg = travrs.GenerativeSegmenter()
        f0 = frames[0]
        whole, sk = block_times([lambda: seg.segment(f0), lambda: felzenszwalb(f0, scale=100, sigma=0.5, min_size=100)], blocks=repeat)
        st = stage_medians(seg, frames, max(1, repeat // len(frames)))
        its = statistics.median(seg.segment(f).params["iterations"] for f in frames)
        rows.append(
            [f"{size[0]}×{size[1]}"]
            + [f"{1e3 * st[k]:.3f}" for k in ("superpixels", "descriptors", "cues", "em")]
            + [f"{1e3 * whole:.3f}", f"{1e3 * sk:.2f}", f"{sk / whole:.1f}×", f"{its:g}"]
        )
    print_table(
        ["frame", "superpixels ms", "descriptors ms", "cues ms", "EM ms", "total ms (one call)", "skimage FH alone ms", "FH / travrs", "EM iterations"],
        rows,
    )


def video(frames: list, repeat: int) -> None:
    print(f"\n## Corridor video, {len(frames)} frames of 160×120, decoded first\n")
    rows = []
    for name, kw in [("temporal (1 EM step per frame)", dict(temporal=True)), ("single image (every frame to convergence)", {})]:
        per_frame, fps, st = [], [], {k: [] for k in STAGES}
        for _ in range(repeat):
            seg = travrs.GenerativeSegmenter(**kw)
            t0 = time.perf_counter()
            for f in frames:
                r = seg.segment(f)
                for k in STAGES:
                    st[k].append(r.timings[k])
            dt = time.perf_counter() - t0
            fps.append(len(frames) / dt)
            per_frame.append(dt / len(frames))
        med = {k: statistics.median(v) for k, v in st.items()}
        rows.append(
            [name]
            + [f"{1e3 * med[k]:.3f}" for k in ("superpixels", "descriptors", "cues", "em")]
            + [f"{1e3 * statistics.median(per_frame):.3f}", f"{statistics.median(fps):.0f}"]
        )
    print_table(["mode", "superpixels ms", "descriptors ms", "cues ms", "EM ms", "per frame ms (wall)", "frames/s"], rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=30)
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
