"""TARTS online adaptation on a synthetic sequence whose road changes from
asphalt to gravel: accuracy with and without adaptation (the paper's TARTS /
TARTS- of Table 1) and the time of ``OnlineAdapter.step`` per frame with and
without an update.

    .venv/bin/python benches/bench_adapter.py [--frames 300] [--width 320 --height 240] [--seed 0]
                                              [--superpixels builtin|skimage|fast_slic]

Segmenter: ``PrototypeSegmenter(HandcraftedBackbone(16), reference)`` (no
model weights), reference = ``seq.reference_image()`` (a 64×64 top-down
patch of the asphalt under the first pose). Scores: precision, recall, F and
IoU of each frame against the exact traversable mask, averaged over the
second half of the sequence (where the gravel is), and over all frames.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import travrs  # noqa: E402
from travrs import metrics, synth  # noqa: E402
from common import print_table  # noqa: E402

PAPER = {  # TARTS Table 1 (RTSD, ORFD-All): P, R, F, IoU in %
    "TARTS- (RTSD)": (93.6, 99.7, 96.5, 93.3),
    "TARTS (RTSD)": (95.1, 99.3, 97.2, 94.5),
    "TARTS- (ORFD-All)": (93.5, 96.2, 94.8, 90.2),
    "TARTS (ORFD-All)": (94.4, 97.0, 95.7, 91.7),
}


def superpixel_fn(name):
    """None: the segmenter's built-in travrs.slic (one Rust call per frame)."""
    if name == "builtin":
        return None
    if name == "skimage":
        from skimage.segmentation import slic

        return lambda img: slic(img, n_segments=400, compactness=30, start_label=0).astype(np.int32)
    from fast_slic.avx2 import SlicAvx2

    return lambda img: SlicAvx2(num_components=400, compactness=30).iterate(np.ascontiguousarray(img)).astype(np.int32)


class TimedSegmenter:
    """Delegates to a PrototypeSegmenter and records how long each segment() took."""

    def __init__(self, seg):
        self.seg = seg
        self.last = 0.0

    def segment(self, image):
        t = time.perf_counter()
        r = self.seg.segment(image)
        self.last = time.perf_counter() - t
        return r

    def update(self, feature, momentum=0.9):
        return self.seg.update(feature, momentum)

    @property
    def prototype(self):
        return self.seg.prototype


def run(frames, seq, adapt, superpixels, **kw):
    seg = TimedSegmenter(travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(16), seq.reference_image(),
                                                   superpixels=superpixel_fn(superpixels)))
    ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.5, 0.0, camera=seq.camera, **kw) if adapt else None
    scores, times, own, kinds = [], [], [], []
    for f in frames:
        n_before = len(ad.updates) if ad else 0
        t = time.perf_counter()
        r = ad.step(f.image, f.pose, stamp=f.stamp) if ad else seg.segment(f.image)
        times.append(time.perf_counter() - t)
        own.append(times[-1] - seg.last)
        new = ad.updates[n_before:] if ad else []
        kinds.append("applied" if any(u.applied for u in new) else ("skipped" if new else "none"))
        scores.append(metrics.binary_scores(r.mask, f.mask))
    return scores, (times, own), kinds, ad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--superpixels", choices=("builtin", "skimage", "fast_slic"), default=None,
                    help="SLIC implementation (default: travrs.slic when built in, else scikit-image)")
    args = ap.parse_args()
    if args.superpixels is None:
        args.superpixels = "builtin" if hasattr(travrs._core, "segment_frame") else "skimage"

    t0 = time.perf_counter()
    seq = synth.default_sequence(args.frames, width=args.width, height=args.height, seed=args.seed)
    frames = list(seq)
    t_render = (time.perf_counter() - t0) / len(frames)
    print(f"# {len(frames)} frames {args.width}×{args.height}, seed {args.seed}; "
          f"rendering {t_render * 1e3:.1f} ms/frame; SLIC: {args.superpixels} (K = 400, compactness 30); "
          f"threads {travrs.get_num_threads()}\n")

    half = len(frames) // 2
    variants = [
        ("no adaptation (TARTS-)", False, {}),
        ("adaptation, paper (TARTS)", True, {}),
        ("adaptation, authors' code (l2 + ≥1 m view)", True, dict(normalize="l2", viewpoint="authors")),
    ]
    rows, timing = [], {}
    for name, adapt, kw in variants:
        scores, times, kinds, ad = run(frames, seq, adapt, args.superpixels, **kw)
        s2 = metrics.summarize(scores[half:])
        s_all = metrics.summarize(scores)
        n_up = f"{len(ad.applied)}/{len(ad.updates)}" if ad else "–"
        rows.append([name, *(100 * s2[m]["mean"] for m in ("precision", "recall", "f_score", "iou")),
                     100 * s_all["iou"]["mean"], n_up])
        timing[name] = (times, kinds)
    print("Second half of the sequence (frames %d–%d), mean over frames, %%:\n" % (half, len(frames) - 1))
    print_table(["method", "P", "R", "F", "IoU", "IoU all frames", "updates applied/due"], rows)
    print("\nThe paper's Table 1 (real data, DINOv3 ViT-S/16), %:\n")
    print_table(["method", "P", "R", "F", "IoU"], [[k, *v] for k, v in PAPER.items()])

    print("\nstep() time per frame, median ms (the first frame excluded); 'adapter' = step() minus the\n"
          "segmenter's segment() inside it (memory, footprint, viewpoint, patch mask, masked mean, EMA):\n")
    trows = []
    base = statistics.median(timing[variants[0][0]][0][0][1:])
    for name, ((times, own), kinds) in timing.items():
        for kind in ("none", "applied", "skipped"):
            sel = [i for i in range(1, len(times)) if kinds[i] == kind]
            if sel:
                label = {"none": "no update due", "applied": "update applied", "skipped": "update due, skipped"}[kind]
                med = statistics.median(times[i] for i in sel)
                trows.append([name, label, len(sel), med * 1e3, med / base,
                              statistics.median(own[i] for i in sel) * 1e3])
    print_table(["method", "frame", "n", "step() ms", "× segment() alone", "adapter ms"], trows)


if __name__ == "__main__":
    main()
