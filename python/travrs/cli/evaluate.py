"""``travrs eval``: predicted masks against ground-truth labels, per image
and overall, and optionally the ROC of the score maps."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from .._messages import one_line
from ._common import Console, UsageError, add_common_options, check_outputs, output_dir


def add_parser(sub: Any) -> None:
    from ..datasets import PROTOCOLS

    p = sub.add_parser(
        "eval",
        help="score predicted masks against ground truth (P, R, F, IoU, accuracy; ROC)",
        description="Pairs each predicted mask PRED/NAME.png (or NAME_mask.png; non-zero = traversable) with the "
        "label file GT/NAME_gt.png or GT/NAME_labels.png (or GT/NAME.png), turns the labels into ground truth "
        "with --protocol, and reports precision, recall, F-score, IoU and accuracy per image and overall (mean, "
        "standard deviation and pooled pixels). PRED may be a `travrs segment` output folder (its masks/ and "
        "scores/ are used). --roc sweeps the decision threshold over the score maps scores/NAME.npy (the log "
        "posterior ratio or the similarity that `segment` writes) and plots the ROC curve.",
    )
    p.add_argument("--pred", required=True, metavar="DIR", help="predicted masks (or a `travrs segment` output folder)")
    p.add_argument("--gt", required=True, metavar="DIR", help="ground-truth label images")
    p.add_argument("--protocol", default="binary", help=f"how labels become ground truth: {', '.join(PROTOCOLS)} "
                   "(default binary: non-zero traversable)")
    p.add_argument("--ignore", default="", metavar="VALUES", help="label values to leave out, comma-separated (e.g. 0,2)")
    p.add_argument("--roc", action="store_true", help="also sweep the threshold on the score maps and plot the ROC")
    p.add_argument("--scores", default=None, metavar="DIR", help="score maps for --roc, and only with it "
                   "(default PRED/scores or PRED/../scores)")
    p.add_argument("--out", default=None, metavar="DIR", help="where to write eval.json, eval.csv, roc.png "
                   "(default: PRED's folder; the segment output folder when PRED is one)")
    p.add_argument("--name", default=None, help="method name in tables and plots (default: from run.json or 'pred')")
    add_common_options(p, threads=False)  # NumPy and the decoders: no Rust kernel runs
    p.set_defaults(func=run, command="eval")


def _find(folder: Path, stem: str, suffixes: Tuple[str, ...], exts: Tuple[str, ...]) -> Optional[Path]:
    for s in suffixes:
        for e in exts:
            q = folder / f"{stem}{s}{e}"
            if q.is_file():
                return q
    return None


def _pairs(pred: Path, gt: Path, label_suffixes: Tuple[str, ...]) -> Tuple[List[Tuple[str, Path, Path]], int]:
    """(name, predicted mask, label file) for every label file of ``gt``
    that has a predicted mask, and the number of label files without one."""
    from ..io import IMAGE_SUFFIXES

    labels: Dict[str, Path] = {}
    plain: Dict[str, Path] = {}
    for q in sorted(gt.iterdir()):
        if not q.is_file() or q.suffix.lower() != ".png":
            continue
        for s in label_suffixes:
            if q.stem.endswith(s):
                labels.setdefault(q.stem[: -len(s)], q)
                break
        else:
            plain[q.stem] = q
    if not labels:  # a folder of plain label images NAME.png
        labels = plain
    out = []
    for name, lab in sorted(labels.items()):
        m = _find(pred, name, ("", "_mask"), (".png",) + tuple(e for e in IMAGE_SUFFIXES if e != ".png"))
        if m is not None:
            out.append((name, m, lab))
    return out, len(labels) - len(out)


def _read_labels(path: Path) -> np.ndarray:
    """A mask or label image (``travrs.io.read_label_image``), decoded in
    full; a file that cannot be read or decoded (missing, truncated, not an
    image) is a usage error whose one-line message names the file."""
    from ..io import read_label_image

    try:
        return read_label_image(path)
    except (OSError, ValueError) as e:  # read_label_image wraps PIL's own errors in ValueError
        msg = one_line(e)
    raise UsageError(msg if str(path) in msg else f"{path}: {msg}")


def _read_scores(path: Path, shape: Tuple[int, ...], valid: np.ndarray) -> np.ndarray:
    """The score map ``path`` for ``--roc``: a float ``NPY`` of ``shape``
    without NaN on the ``valid`` pixels; anything else is a usage error
    naming the file."""
    try:
        sc = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        raise UsageError(f"--roc: {path}: not a NumPy score map ({one_line(e)})") from None
    if not isinstance(sc, np.ndarray):  # an .npz archive under a .npy name
        raise UsageError(f"--roc: {path}: not a NumPy score map (an .npz archive, not one array)")
    if sc.shape != shape or not np.issubdtype(sc.dtype, np.floating):
        raise UsageError(f"--roc: {path}: expected a float map of shape {shape}, got {sc.dtype} {sc.shape}")
    if np.isnan(sc[valid]).any():
        raise UsageError(f"--roc: {path}: holds NaN values")
    return sc


def roc_csv_rows(curve: Any, points: int = 2000) -> List[List[Any]]:
    """The rows ``[threshold, fpr, tpr]`` of ``roc.csv``: the curve's first
    point (no threshold: nothing predicted), every ``step``-th one and its
    last, with ``step`` rounded up so that there are at most ``points`` + 2
    (rounded down, 3999 thresholds gave 4000 rows)."""
    step = max(1, -(-len(curve.thresholds) // points))
    idx = np.unique(np.r_[np.arange(0, len(curve.fpr), step), len(curve.fpr) - 1])
    return [[("" if i == 0 else float(curve.thresholds[i - 1])), float(curve.fpr[i]), float(curve.tpr[i])] for i in idx]


#: The statistics over the images, in the order of the table's columns and of eval.csv's summary rows.
STATISTICS = ("mean", "std", "pooled")


def per_image_columns() -> List[str]:
    """The fields of a per-image result, in eval.json's ``per_image`` and
    eval.csv's columns: the name, the measures, the four confusion counts."""
    from .. import metrics

    return ["name", *metrics.MEASURES, "tp", "fp", "fn", "tn"]


def eval_csv(per_image: List[List[Any]], summary: Dict[str, Dict[str, float]]) -> Tuple[List[str], List[List[Any]]]:
    """The header and rows of ``eval.csv``: one row per image (``name``, the
    measures, the four confusion counts), then one per statistic of
    ``STATISTICS`` (``name`` the statistic, no counts). The last column,
    ``row``, says which a row is (``image`` or ``summary``): an image named
    ``mean.png`` is otherwise a row like the mean's. It is the last so that
    readers of the earlier columns, by name or by position, read the same."""
    from .. import metrics

    headers = per_image_columns() + ["row"]
    rows = [list(r) + ["image"] for r in per_image]
    rows += [[stat] + [summary[k][stat] for k in metrics.MEASURES] + ["", "", "", "", "summary"] for stat in STATISTICS]
    return headers, rows


def _write_all(out: Path, outputs: List[Tuple[Path, Callable[[Path], Path]]]) -> None:
    """Writes every output (each atomically), in order. If one fails or the
    run is interrupted part-way, the files this run already wrote are
    removed, and so are the folders it created for them (when left empty)."""
    made: List[Path] = []  # the folders mkdir will create, deepest first
    q = out
    while not q.exists() and q != q.parent:
        made.append(q)
        q = q.parent
    done: List[Path] = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for path, write in outputs:
            write(path)
            done.append(path)
    except BaseException:
        for path in done:
            try:
                path.unlink()
            except OSError:
                pass
        for path in made:
            try:
                path.rmdir()
            except OSError:
                break  # not empty (or gone): leave it and the folders above it
        raise


def run(args: argparse.Namespace, console: Console) -> int:
    from .. import metrics
    from ..datasets import get_protocol, ground_truth
    from ..report import format_table, write_csv, write_json

    if args.scores is not None and not args.roc:
        raise UsageError("--scores: has no effect without --roc (the score maps are read for the ROC only)")
    pred = Path(args.pred)
    gt = Path(args.gt)
    for opt, d in (("--pred", pred), ("--gt", gt)):
        if not d.is_dir():
            raise UsageError(f"{opt}: {d}: {'no such folder' if not d.exists() else 'not a folder'}")
    try:
        ignore = [int(v) for v in args.ignore.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--ignore: expected comma-separated integers such as 0,2, got {args.ignore!r}") from None
    try:
        protocol = get_protocol(args.protocol, ignore)
    except ValueError as e:
        raise UsageError(f"--protocol: {str(e).replace('protocol: ', '', 1)}") from None
    run_dir = None
    if (pred / "masks").is_dir():
        run_dir, pred = pred, pred / "masks"
    name = args.name
    if name is None and run_dir is not None and (run_dir / "run.json").is_file():
        import json

        try:
            name = json.loads((run_dir / "run.json").read_text()).get("method")
        except (OSError, ValueError):
            name = None
    name = name or "pred"
    pairs, unmatched = _pairs(pred, gt, protocol.label_suffixes)
    if not pairs:
        raise UsageError(f"--pred/--gt: no predicted mask in {pred} matches a label file in {gt} "
                         f"(expected NAME.png or NAME_mask.png beside NAME{'/NAME'.join(protocol.label_suffixes)}.png)")
    score_dir: Optional[Path] = None
    if args.roc:
        cands = [Path(args.scores)] if args.scores else [pred / "scores", pred.parent / "scores", pred]
        for c in cands:
            if c.is_dir() and all((c / f"{n}.npy").is_file() for n, _, _ in pairs):
                score_dir = c
                break
        if score_dir is None:
            where = ", ".join(str(c) for c in cands)
            raise UsageError(f"--roc: score maps NAME.npy for all {len(pairs)} images not found in {where}")
    out = output_dir(args.out, str(run_dir if run_dir is not None else pred))

    # Every input is read and checked, and everything computed, before the
    # first file is written: a bad input, a failed ROC or Ctrl-C leaves no output.
    per: List[Any] = []
    rows = []
    roc_s, roc_p, roc_v = [], [], []
    for n, mpath, lpath in console.progress(pairs, total=len(pairs), desc="eval"):
        mask = _read_labels(mpath) > 0
        lab = _read_labels(lpath)
        if mask.shape != lab.shape[:2]:
            raise UsageError(f"{mpath}: size {mask.shape[1]}×{mask.shape[0]} differs from its labels' "
                             f"{lab.shape[1]}×{lab.shape[0]} ({lpath})")
        pos, valid = ground_truth(lab, protocol)
        s = metrics.binary_scores(mask, pos, valid)
        per.append(s)
        rows.append([n] + [getattr(s, k) for k in metrics.MEASURES] + [s.tp, s.fp, s.fn, s.tn])
        if score_dir is not None:
            roc_s.append(_read_scores(score_dir / f"{n}.npy", mask.shape, valid))
            roc_p.append(pos)
            roc_v.append(valid)
    summ = metrics.summarize(per)
    result: Dict[str, Any] = {
        "command": "eval",
        "name": name,
        "protocol": protocol.name,
        "ignore": list(protocol.ignore),
        "images": len(per),
        "labels_without_prediction": unmatched,
        "summary": summ,
        "per_image": [dict(zip(per_image_columns(), r)) for r in rows],
    }
    headers = ["measure", "mean %", "sd %", "pooled %"]
    table = format_table(headers, [[k] + [f"{100 * summ[k][a]:.1f}" for a in STATISTICS]
                                   for k in metrics.MEASURES])
    # (path, writer) of every output, in the order written; eval.json last.
    outputs: List[Tuple[Path, Callable[[Path], Path]]] = []
    csv_headers, csv_rows = eval_csv(rows, summ)
    outputs.append((out / "eval.csv", lambda q: write_csv(q, csv_headers, csv_rows)))
    if score_dir is not None:
        import io as _io

        from .. import plots
        from ..io import write_bytes_atomic

        try:
            curve = metrics.roc_curve(roc_s, roc_p, roc_v)
        except ValueError as e:
            raise UsageError(f"--roc: {e}") from None
        pooled = per[0]
        for s in per[1:]:
            pooled = pooled + s
        op = (pooled.fp / max(1, pooled.fp + pooled.tn), pooled.tp / max(1, pooled.tp + pooled.fn))
        fig = plots.roc_figure({name: curve}, {name: op}, f"ROC, {len(per)} images ({protocol.name}); dot: the masks")
        buf = _io.BytesIO()
        fig.savefig(buf, format="png")  # rendered now, written with the others
        png = buf.getvalue()
        outputs.append((out / "roc.png", lambda q: write_bytes_atomic(q, png)))
        roc_rows = roc_csv_rows(curve)
        outputs.append((out / "roc.csv", lambda q: write_csv(q, ["threshold", "fpr", "tpr"], roc_rows)))
        result["roc"] = {"auc": curve.auc, "positives": curve.positives, "negatives": curve.negatives,
                         "operating_point": {"fpr": op[0], "tpr": op[1]}, "scores": str(score_dir)}
    outputs.append((out / "eval.json", lambda q: write_json(q, result)))
    files = [q for q, _ in outputs]
    result["files"] = [str(f) for f in files]
    # Nothing is written yet: a blocked output, or one that is an input (a
    # mask named roc.png in a PRED that is also the output folder), is refused.
    check_outputs("--out", files, inputs=[q for _, m, lab in pairs for q in (m, lab)]
                  + ([score_dir / f"{n}.npy" for n, _, _ in pairs] if score_dir is not None else []))
    _write_all(out, outputs)
    console.print(f"travrs eval: {name}, {len(per)} images, protocol {protocol.name}"
                  + (f", ignoring {list(protocol.ignore)}" if protocol.ignore else "")
                  + (f" ({unmatched} label files without a prediction left out)" if unmatched else ""))
    console.print()
    console.print(table)
    if "roc" in result:
        console.print(f"\nROC AUC {result['roc']['auc']:.4f} over {curve.positives + curve.negatives} pixels "
                      f"(the masks' operating point: FPR {op[0]:.3f}, TPR {op[1]:.3f})")
    console.print(f"\nWrote {', '.join(str(f) for f in files)}")
    console.emit_json(result)
    return 0
