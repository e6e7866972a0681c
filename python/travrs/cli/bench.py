"""``travrs bench``: per-stage timings of both pipelines on generated frames,
and the superpixel step beside the installed peers, with ratios."""

from __future__ import annotations

import argparse
import os
from typing import Any, Dict, List

from ._common import Console, UsageError, add_common_options, check_outputs, output_dir


#: Timed calls per contender: by default, and with --quick.
REPEAT, QUICK_REPEAT = 10, 3


def add_parser(sub: Any) -> None:
    p = sub.add_parser(
        "bench",
        help="per-stage timings of both pipelines beside fast-slic, scikit-image and OpenCV",
        description="Times both pipelines stage by stage on synthetic frames at the papers' sizes (generative: "
        "160x120 and 640x480; TARTS with the HandcraftedBackbone: 480x480 and 640x480), and the superpixel step "
        "beside the installed peers (fast-slic, scikit-image, OpenCV ximgproc), round-robin in one process; "
        "medians and ratios. Writes bench.md and bench.json to --out.",
    )
    # --repeat defaults to None, so that one given with --quick (which sets 3) is seen and refused.
    p.add_argument("--repeat", type=int, default=None, help=f"timed calls per contender (default {REPEAT})")
    p.add_argument("--quick", action="store_true", help=f"one small size per pipeline and {QUICK_REPEAT} timed "
                   "calls: a smoke run (not with --repeat)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default ./travrs-bench)")
    add_common_options(p)
    p.set_defaults(func=run, command="bench")


def tables(res: Dict[str, Any]) -> List[str]:
    """The Markdown tables of a ``benchmark.run_all`` result."""
    from ..report import format_table

    parts = []
    g = res["generative"]
    if g:
        keys = ["superpixels", "descriptors", "cues", "em", "paint", "total"]
        parts.append("Generative model (GenerativeSegmenter, single image, paper defaults), ms per frame:\n\n"
                     + format_table(["frame"] + keys, [[s] + [v[k] for k in keys] for s, v in g.items()]))
    t = res["tarts"]
    if t:
        keys = ["backbone", "slic", "alignment", "similarity", "threshold", "paint", "total"]
        parts.append("TARTS (HandcraftedBackbone + one Rust call), ms per frame:\n\n"
                     + format_table(["frame"] + keys, [[s] + [v[k] for k in keys] for s, v in t.items()]))
    for kind, what in (("felzenszwalb", "Felzenszwalb (σ 0.5, k 100, min 100)"), ("slic", "SLIC (K 400, compactness 30)")):
        for s, rows in res[kind].items():
            parts.append(f"{what} at {s}, superpixels alone:\n\n"
                         + format_table(["implementation", "ms", "× travrs time"], [list(r) for r in rows]))
    return parts


def run(args: argparse.Namespace, console: Console) -> int:
    if args.quick and args.repeat is not None:
        raise UsageError(f"--repeat: has no effect with --quick (a smoke run times {QUICK_REPEAT} calls); "
                         "leave one of them out")
    repeat = QUICK_REPEAT if args.quick else (REPEAT if args.repeat is None else args.repeat)
    if repeat < 1:
        raise UsageError(f"--repeat: expected an integer >= 1, got {repeat}")
    out = output_dir(args.out, "travrs-bench")
    md, js = out / "bench.md", out / "bench.json"
    check_outputs("--out", [md, js])  # before the minutes of timing
    # fast-slic's OpenMP threads otherwise spin after each call and steal the cores from the next contender.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    from .. import __version__, get_num_threads
    from ..benchmark import run_all
    from ..io import write_text_atomic
    from ..report import write_json

    head = (f"travrs {__version__}, {get_num_threads()} threads, median of {repeat} calls, round-robin; "
            "synthetic frames (travrs.synth)")
    console.print(head + " ...")
    res = run_all(repeat, quick=args.quick, progress=lambda s: console.print(f"  timing {s}"))
    text = "\n\n".join(tables(res))
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(md, head + "\n\n" + text + "\n")
    res["header"] = head
    write_json(js, res)
    console.print()
    console.print(text)
    console.print(f"\nWrote {md} and {js}")
    console.emit_json(res)
    return 0
