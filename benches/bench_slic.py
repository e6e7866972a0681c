"""SLIC: travrs.slic against fast-slic (AVX2) and scikit-image, in one process.

For each image size, the labelled images of the evaluation data (ycor,
camvid, static-traversability) are resized with area interpolation, and each
method segments the same images with K = 400, compactness 30, 10 iterations.
Times are medians over images and repeats, run round-robin (each repeat
runs every method over all images, method after method) so that load drifts
on a shared machine affect every method alike; the ratio is each method's
median over travrs.slic's. Quality is the mean boundary recall
within 2 px and the undersegmentation error against the ground-truth
segments (connected regions of each class map), with the mean number of
superpixels, over all the labelled images by default (--quality-images):
a few images per dataset time the methods well but leave means that move by
about 0.01 from one subset to another. Below each table, each travrs row's
per-image differences from fast-slic (mean ± standard error, paired on the
same images) say whether a gap in recall or error is more than that noise.

Compactness scales: travrs (distance="euclidean") and scikit-image use the
SLIC paper's D = sqrt(d_lab² + (d_xy/S)² m²) on CIELAB; fast-slic uses
Manhattan distances, |ΔL|+|Δa|+|Δb| + (m/S)(|Δx|+|Δy|), so the same
compactness 30 gives it less compact superpixels (higher recall, different
shapes). It is fed RGB uint8 as the TARTS authors do (it converts to Lab
itself) with its defaults (min_size_factor 0.25, subsample_stride 3).
travrs(distance="manhattan", min_size_factor=0.25) is the like-for-like row.

Usage: python benches/bench_slic.py [--sizes 320x240,640x480,1280x720]
       [--images 10] [--quality-images 0] [--repeat 11] [--sk-repeat 2]
         (--images: per dataset, for the times; --quality-images: per
         dataset, for recall and error, 0 for all)
       python benches/bench_slic.py --ablation [--images 40] [--sizes 640x480]
         (quality only: travrs.slic's subsample, merge, distance and
         min_size_factor options)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Callable, Dict, List, Sequence, Tuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import data_dir, print_table  # noqa: E402

import travrs  # noqa: E402
from travrs import metrics  # noqa: E402
from travrs.datasets import load_labelled  # noqa: E402

K, COMPACTNESS, MAX_ITER = 400, 30.0, 10
DATASETS = [("ycor", "ycor-trail"), ("camvid", "camvid-road"), ("static-traversability", "static")]


def methods() -> Dict[str, Callable[[np.ndarray], np.ndarray]]:
    out: Dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "travrs.slic": lambda img: travrs.slic(img, K, COMPACTNESS, MAX_ITER),
        "travrs.slic manhattan, msf 0.25": lambda img: travrs.slic(
            img, K, COMPACTNESS, MAX_ITER, distance="manhattan", min_size_factor=0.25
        ),
        "travrs.slic subsample=1": lambda img: travrs.slic(img, K, COMPACTNESS, MAX_ITER, subsample=1),
    }
    try:
        from fast_slic.avx2 import SlicAvx2

        # A new model per call: iterate() on a used model starts from the
        # previous image's centres.
        out["fast-slic SlicAvx2"] = lambda img: SlicAvx2(num_components=K, compactness=COMPACTNESS).iterate(
            img, max_iter=MAX_ITER
        )
    except ImportError:
        print("fast_slic not importable: skipped", file=sys.stderr)
    try:
        from skimage.segmentation import slic as sk_slic

        out["skimage.segmentation.slic"] = lambda img: sk_slic(
            img, n_segments=K, compactness=COMPACTNESS, max_num_iter=MAX_ITER, start_label=0
        )
    except ImportError:
        print("scikit-image not importable: skipped", file=sys.stderr)
    return out


def load(size: Tuple[int, int], per_dataset: int) -> List[Tuple[np.ndarray, np.ndarray]]:
    """The first ``per_dataset`` labelled images of each dataset (0: all),
    resized to ``size``, with their ground-truth segments."""
    root = data_dir()
    if root is None:
        raise SystemExit("evaluation data not found: set TRAVRS_DATA or place it at ../shared/data")
    items = []
    for folder, protocol in DATASETS:
        for i, item in enumerate(load_labelled(root / folder, protocol, size=size)):
            if per_dataset and i >= per_dataset:
                break
            items.append((np.ascontiguousarray(item.image), metrics.connected_segments(item.labels)))
    return items


def paired(a: np.ndarray, b: np.ndarray) -> str:
    """Mean ± standard error of the per-image differences ``a - b``."""
    d = a - b
    se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else float("nan")
    return f"{float(d.mean()):+.4f} ± {se:.4f}"


def run(sizes: Sequence[Tuple[int, int]], per_dataset: int, quality_per_dataset: int, repeat: int,
        sk_repeat: int) -> None:
    fns = methods()
    names = list(fns)
    quality_set = f"{quality_per_dataset} per dataset" if quality_per_dataset else "all"
    print(f"travrs {travrs.__version__}, {travrs.get_num_threads()} threads; K = {K}, compactness {COMPACTNESS:g}, "
          f"max_iter {MAX_ITER}; times on {per_dataset} images per dataset, quality on {quality_set} labelled "
          f"images ({', '.join(d for d, _ in DATASETS)})")
    for size in sizes:
        # Quality: per image, (recall, error, superpixels) of each method.
        labelled = load(size, quality_per_dataset)
        quality: Dict[str, np.ndarray] = {}
        for n in names:
            quality[n] = np.array(
                [
                    (metrics.boundary_recall(lab, gt, 2), metrics.undersegmentation_error(lab, gt), int(lab.max()) + 1)
                    for lab, gt in ((fns[n](img), gt) for img, gt in labelled)
                ],
                dtype=float,
            )
        images = load(size, per_dataset)
        # Round-robin timing: every repeat runs every method over all the
        # images (scikit-image, much slower, only on its first repeats).
        # Methods alternate by blocks of images rather than call by call, so
        # that one library's idle worker threads (rayon's, OpenMP's) spinning
        # after its call do not land in the other's timings.
        samples: Dict[str, List[float]] = {n: [] for n in names}
        for n in names:  # warm-up
            fns[n](images[0][0])
        for r in range(repeat):
            for n in names:
                if n.startswith("skimage") and r >= sk_repeat:
                    continue
                for img, _ in images:
                    t = time.perf_counter()
                    fns[n](img)
                    samples[n].append(time.perf_counter() - t)
        med = {n: statistics.median(samples[n]) * 1e3 for n in names}
        base = med["travrs.slic"]
        rows = []
        for n in names:
            q = quality[n]
            rows.append([n, med[n], med[n] / base, float(q[:, 0].mean()), float(q[:, 1].mean()), float(q[:, 2].mean())])
        print(f"\n{size[0]}x{size[1]} (times: median ms over {len(images)} images; quality: means over "
              f"{len(labelled)} images)\n")
        print_table(["method", "median ms", "x travrs.slic", "boundary recall @2", "underseg. error", "superpixels"], rows)
        ref = "fast-slic SlicAvx2"
        if ref in quality:
            print(f"\nPer-image differences from {ref} (mean ± standard error, {len(labelled)} images):\n")
            print_table(
                ["method", "speed-up", "recall difference", "error difference"],
                [
                    [n, med[ref] / med[n], paired(quality[n][:, 0], quality[ref][:, 0]),
                     paired(quality[n][:, 1], quality[ref][:, 1])]
                    for n in names
                    if n.startswith("travrs")
                ],
            )


def ablation(sizes: Sequence[Tuple[int, int]], per_dataset: int) -> None:
    """Boundary recall / undersegmentation error of travrs.slic's options."""
    variants: List[Tuple[str, Dict[str, object]]] = [
        (f"subsample={s}", {"subsample": s}) for s in (1, 2, 3, 4, 5)
    ]
    variants += [
        ("merge='largest'", {"merge": "largest"}),
        ("min_size_factor=0.25", {"min_size_factor": 0.25}),
        ("distance='manhattan'", {"distance": "manhattan"}),
        ("distance='manhattan', min_size_factor=0.25", {"distance": "manhattan", "min_size_factor": 0.25}),
        ("distance='manhattan', subsample=1", {"distance": "manhattan", "subsample": 1}),
    ]
    for size in sizes:
        images = load(size, per_dataset)
        rows = []
        for name, kw in [("defaults", {})] + variants:
            q = np.array(
                [
                    (metrics.boundary_recall(lab, gt, 2), metrics.undersegmentation_error(lab, gt), int(lab.max()) + 1)
                    for lab, gt in ((travrs.slic(img, K, COMPACTNESS, MAX_ITER, **kw), gt) for img, gt in images)
                ],
                dtype=float,
            )
            rows.append([name, float(q[:, 0].mean()), float(q[:, 1].mean()), float(q[:, 2].mean())])
        print(f"\n{size[0]}x{size[1]} ({len(images)} images), travrs.slic(K={K}, compactness={COMPACTNESS:g}, **options)\n")
        print_table(["options", "boundary recall @2", "underseg. error", "superpixels"], rows)


def main(argv: Sequence[str] = ()) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="320x240,640x480,1280x720")
    ap.add_argument("--images", type=int, default=10, help="images per dataset for the times")
    ap.add_argument("--quality-images", type=int, default=0,
                    help="images per dataset for recall and error (default 0: all)")
    ap.add_argument("--repeat", type=int, default=11)
    ap.add_argument("--sk-repeat", type=int, default=2, help="repeats for scikit-image (slow)")
    ap.add_argument("--ablation", action="store_true", help="quality of travrs.slic's options only")
    a = ap.parse_args(list(argv) or None)
    sizes = [tuple(int(v) for v in s.split("x")) for s in a.sizes.split(",")]
    if a.ablation:
        ablation(sizes, a.images)  # type: ignore[arg-type]
    else:
        run(sizes, a.images, a.quality_images, a.repeat, a.sk_repeat)  # type: ignore[arg-type]


if __name__ == "__main__":
    main(sys.argv[1:])
