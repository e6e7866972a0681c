"""Accuracy of the generative traversability model, and the paper's
initialisation experiment (§3.1.2), with travrs's own superpixels.

    python benches/eval_generative.py            # accuracy table + 100-init experiment
    python benches/eval_generative.py --inits 0  # accuracy table only

Accuracy: mean pixel accuracy (and std, worst cases) of each configuration
on the Static Traversability images (protocol "static"), and, as a check of
generalisation on data the design never looked at, on CamVid (protocol
"camvid-road") and Yamaha-CMU (protocol "ycor-trail", safe window moved above
the vehicle's hood), all at 160×120 as in the paper. The paper reports 91.62%
(std 8.78%) on its 100 static images.

Initialisation experiment: every static image segmented from `--inits`
random initialisations (rates drawn uniformly in [0.01, 10.01] on each cue's
scale, at most 10 EM iterations); reported: the share of images whose results
take at most two distinct values (paper: 89% "converged to 1-2 identical
FPR-TPR values"), the mean accuracy and its spread. Twice: as travrs does it
(g_max is the data's maximum from the start, ``init="random"``), and
literally, g_max drawn too (``g̃ · max x`` for the first E-step, through
``fit_generative_model``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import data_dir, print_table  # noqa: E402

import travrs  # noqa: E402
from travrs.datasets import load_labelled  # noqa: E402

SIZE = (160, 120)
# Yamaha-CMU: the hood covers the bottom rows; the window sits above it
# (same size as the paper's, 21 rows higher).
YCOR_WINDOW = (53, 82, 53, 15)

CONFIGS: List[Tuple[str, Dict]] = [
    ("as printed: eq. 8 step, α₂ > 0, uniform start", dict(truncation="paper", obstacle_rate="increasing", init="uniform")),
    ("exact MLE, α₂ > 0, uniform start", dict(obstacle_rate="increasing", init="uniform")),
    ("exact MLE, free α₂, uniform start", dict(init="uniform")),
    ("default: exact MLE, free α₂, safe-window start", dict()),
    ("default, grey superpixels (the authors')", dict(grey=True)),
    ("default + morphology post-filter", dict(post_filter="morphology")),
    ("default with the printed eq. 8 step (α₂ > 0)", dict(truncation="paper")),
    ("default with α₂ > 0", dict(obstacle_rate="increasing")),
]


def accuracies(images, **kw) -> np.ndarray:
    seg = travrs.GenerativeSegmenter(**kw)
    out = []
    for li in images:
        m = seg.segment(li.image).mask
        out.append((m[li.valid] == li.positive[li.valid]).mean())
    return np.array(out)


def accuracy_table(d: Path) -> None:
    static = list(load_labelled(d / "static-traversability", "static"))
    camvid = list(load_labelled(d / "camvid", "camvid-road", size=SIZE))
    ycor = list(load_labelled(d / "ycor", "ycor-trail", size=SIZE))
    rows = []
    worst = {}
    for name, kw in CONFIGS:
        a = accuracies(static, **kw)
        c = accuracies(camvid, **kw)
        y = accuracies(ycor, safe_window=YCOR_WINDOW, **kw)
        worst[name] = sorted(zip(a, [li.name for li in static]))[:5]
        rows.append([name, f"{100 * a.mean():.2f} ± {100 * a.std():.2f}", f"{100 * a.min():.1f}", f"{100 * c.mean():.2f} ± {100 * c.std():.2f}", f"{100 * y.mean():.2f} ± {100 * y.std():.2f}"])
    print("\n## Mean pixel accuracy, % (mean ± std over images)\n")
    print_table(["configuration", f"static ({len(static)})", "static worst", f"camvid-road ({len(camvid)})", f"ycor-trail ({len(ycor)})"], rows)
    print("\nWorst static images (accuracy %, name):\n")
    for name in (CONFIGS[0][0], CONFIGS[3][0]):
        print(f"- {name}: " + ", ".join(f"{n} {100 * v:.1f}" for v, n in worst[name]))


def init_runs(li, inits: int, seed: int, draw_g: bool):
    """`inits` random starts on one image: (distinct masks, accuracies)."""
    seg = travrs.GenerativeSegmenter(init="random", seed=seed)
    labels = seg.superpixels(li.image)
    results, accs = set(), []
    if not draw_g:
        for _ in range(inits):
            m = seg.segment(li.image, labels=labels).mask
            results.add(m.tobytes())
            accs.append((m == li.positive).mean())
        return results, accs
    hs = travrs.superpixel_histograms(li.image, labels)
    x = travrs.traversability_cues(li.image, labels)
    h = li.image.shape[0]
    lam0 = hs["sizes"].sum() / (hs["sizes"] * hs["rows"]).sum()
    xmax = np.maximum(x.max(0), 1e-300)
    rng = np.random.default_rng(seed)
    for _ in range(inits):
        rates = rng.uniform(0.01, 10.01, (6, 2)) / xmax[:, None]
        g_max = rng.uniform(0.01, 10.01) * xmax
        r = travrs.fit_generative_model(x, hs["sizes"], hs["rows"], h, rates=rates, g_max=g_max, lam=lam0, max_iter=10)
        m = r["log_ratio"][labels] >= 0
        results.add(m.tobytes())
        accs.append((m == li.positive).mean())
    return results, accs


def init_experiment(d: Path, inits: int) -> None:
    static = list(load_labelled(d / "static-traversability", "static"))
    rows = []
    for name, draw_g in [("travrs (g_max = data maximum)", False), ("literal (g_max drawn too)", True)]:
        n_distinct, mean_acc, spread = [], [], []
        for i, li in enumerate(static):
            results, accs = init_runs(li, inits, 1000 + i, draw_g)
            n_distinct.append(len(results))
            mean_acc.append(np.mean(accs))
            spread.append(np.std(accs))
        n_distinct = np.array(n_distinct)
        rows.append(
            [
                name,
                f"{100 * np.mean(n_distinct <= 2):.0f}%",
                f"{100 * np.mean(n_distinct == 1):.0f}%",
                f"{np.median(n_distinct):g} / {n_distinct.max()}",
                f"{100 * np.mean(mean_acc):.2f} ± {100 * np.std(mean_acc):.2f}",
                f"{100 * np.mean(spread):.2f} / {100 * np.max(spread):.2f}",
            ]
        )
    fixed = accuracies(static)
    print(f"\n## Initialisation experiment: {inits} random initialisations per image, at most 10 iterations\n")
    print_table(
        ["random start", "images with <= 2 results (paper 89%)", "with 1 result", "results per image median / max", "accuracy % (mean of per-image means ± std)", "within-image std % mean / max"],
        rows,
    )
    print(f"\nFixed (safe-window) start, for comparison: {100 * fixed.mean():.2f} ± {100 * fixed.std():.2f}%")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--inits", type=int, default=100)
    args = ap.parse_args()
    d = data_dir()
    if d is None:
        sys.exit("evaluation data not found: set TRAVRS_DATA")
    accuracy_table(d)
    if args.inits > 0:
        init_experiment(d, args.inits)


if __name__ == "__main__":
    main()
