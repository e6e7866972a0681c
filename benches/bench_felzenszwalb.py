"""Felzenszwalb–Huttenlocher superpixels: travrs against OpenCV and scikit-image.

Times ``travrs.felzenszwalb``, ``cv2.ximgproc.segmentation.createGraphSegmentation``
and ``skimage.segmentation.felzenszwalb`` in one process, round-robin, on the
same Yamaha-CMU off-road frames resized to 1280×720, 640×480 and 160×120
(σ = 0.5, k = 100, min = 100: the generative model's parameters). Beside each
median time it prints the ratio to travrs, the number of segments, boundary
recall within 2 px and undersegmentation error against the connected regions
of the frame's ground-truth classes, and the adjusted Rand index against
scikit-image's segmentation. A second pass times travrs and OpenCV back to
back (blocks of consecutive calls on one frame, as a video loop makes them,
the blocks alternated): round-robin, each call follows the other libraries'
and finds the caches and the thread pool as they left them. Not a test:
timings on a shared machine are noisy.

    python benches/bench_felzenszwalb.py [--images 3] [--repeat 0]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import blocked_times, data_dir, interleaved_times, print_table  # noqa: E402

import travrs  # noqa: E402
from travrs import metrics  # noqa: E402
from travrs.io import list_images, read_image, read_label_image  # noqa: E402

SIGMA, K, MIN_SIZE = 0.5, 100.0, 100
SIZES = [(1280, 720), (640, 480), (160, 120)]
# Round-robin repetitions per image: enough for a stable median, few enough
# that scikit-image at 1280×720 (about a second a call) stays bearable.
DEFAULT_REPEAT = {(1280, 720): 3, (640, 480): 11, (160, 120): 60}
# Back-to-back pass: blocks of BLOCK timed calls per method, alternated this many times.
BLOCK = 5
BLOCK_ROUNDS = {(1280, 720): 2, (640, 480): 4, (160, 120): 12}


def frames(count: int):
    """The first ``count`` labelled YCOR frames: (name, RGB image, class map)."""
    root = data_dir()
    if root is None:
        sys.exit("evaluation data not found: set TRAVRS_DATA or place it at ../shared/data")
    paths = [p for p in list_images(root / "ycor") if not p.stem.endswith("_labels")][:count]
    return [(p.stem, read_image(p), read_label_image(p.with_name(p.stem + "_labels.png"))) for p in paths]


def methods(threads: int):
    seg = cv2.ximgproc.segmentation.createGraphSegmentation(SIGMA, K, MIN_SIZE)
    from skimage.segmentation import felzenszwalb as sk_felzenszwalb

    return [
        (f"travrs ({threads} threads)", lambda img: travrs.felzenszwalb(img, sigma=SIGMA, k=K, min_size=MIN_SIZE)),
        ("OpenCV createGraphSegmentation", lambda img: seg.processImage(img)),
        ("scikit-image felzenszwalb", lambda img: sk_felzenszwalb(img, scale=K, sigma=SIGMA, min_size=MIN_SIZE)),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=3, help="YCOR frames to use (default 3)")
    ap.add_argument("--repeat", type=int, default=0, help="round-robin repetitions (default: by size)")
    args = ap.parse_args()
    threads = travrs.get_num_threads()
    data = frames(args.images)
    meths = methods(threads)
    print(f"travrs {travrs.__version__}, OpenCV {cv2.__version__}, {threads} travrs threads, {len(data)} YCOR frames")
    print(f"sigma={SIGMA} k={K} min_size={MIN_SIZE}; times are medians over frames of per-frame medians;")
    print("'travrs (1 thread)' is timed in a second pass against OpenCV and scaled to the first pass's OpenCV time;")
    print(f"'back to back': blocks of {BLOCK} consecutive calls per method on each frame, alternated (travrs and OpenCV)\n")
    headers = ["size", "method", "ms", "× travrs", "ms back to back", "× travrs back to back", "segments", "BR@2", "UE",
               "ARI vs skimage"]
    rows = []
    for w, h in SIZES:
        repeat = args.repeat or DEFAULT_REPEAT[(w, h)]
        names = [name for name, _ in meths] + ["travrs (1 thread)"]
        per = {name: {"t": [], "b2b": [], "n": [], "br": [], "ue": [], "ari": []} for name in names}
        for _, full, classes in data:
            img = cv2.resize(full, (w, h), interpolation=cv2.INTER_AREA)
            gt = metrics.connected_segments(cv2.resize(classes, (w, h), interpolation=cv2.INTER_NEAREST))
            fns = [(lambda f=f: f(img)) for _, f in meths]
            times = interleaved_times(fns, repeat=repeat, warmup=1)
            outs = [np.asarray(f(img)) for _, f in meths]
            # travrs on one thread: a second round-robin pass against OpenCV.
            travrs.set_num_threads(1)
            try:
                t1, t_cv = interleaved_times(fns[:2], repeat=repeat, warmup=1)
                outs.append(np.asarray(meths[0][1](img)))
            finally:
                travrs.set_num_threads(0)
            times.append(t1 * times[1] / t_cv)  # on the first pass's OpenCV scale
            for name, t in zip(names, blocked_times(fns[:2], block=BLOCK, rounds=BLOCK_ROUNDS[(w, h)])):
                per[name]["b2b"].append(t)
            ref = outs[len(meths) - 1]
            for name, t, lab in zip(names, times, outs):
                d = per[name]
                d["t"].append(t)
                d["n"].append(int(lab.max()) + 1)
                d["br"].append(metrics.boundary_recall(lab, gt, 2))
                d["ue"].append(metrics.undersegmentation_error(lab, gt))
                d["ari"].append(metrics.adjusted_rand_index(lab, ref))
        base = statistics.median(per[names[0]]["t"])
        base_b2b = statistics.median(per[names[0]]["b2b"])
        for name in names:
            d = per[name]
            t = statistics.median(d["t"])
            b2b = statistics.median(d["b2b"]) if d["b2b"] else None
            rows.append([
                f"{w}×{h}",
                name,
                round(t * 1e3, 2),
                round(t / base, 1),
                "" if b2b is None else round(b2b * 1e3, 2),
                "" if b2b is None else round(b2b / base_b2b, 1),
                round(statistics.mean(d["n"])),
                round(statistics.mean(d["br"]), 3),
                round(statistics.mean(d["ue"]), 4),
                round(statistics.mean(d["ari"]), 4),
            ])
    print_table(headers, rows)


if __name__ == "__main__":
    main()
