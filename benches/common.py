"""Helpers shared by the benchmark scripts: timing, data, tables.

Benchmarks compare travrs with the library a user would otherwise pick, in
one process, on the same inputs, and print medians and ratios. They are
never tests: wall-clock times on shared machines are noisy.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path
from typing import Callable, List, Optional, Sequence

ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Optional[Path]:
    """The evaluation data: $TRAVRS_DATA, else ../shared/data beside the checkout."""
    env = os.environ.get("TRAVRS_DATA")
    for c in ([Path(env)] if env else []) + [ROOT.parent / "shared" / "data"]:
        if c.is_dir():
            return c
    return None


def median_time(fn: Callable[[], object], repeat: int = 15, warmup: int = 2) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeat`` runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def interleaved_times(fns: Sequence[Callable[[], object]], repeat: int = 15, warmup: int = 2) -> List[float]:
    """Median times of several functions run round-robin, so that machine
    load drifts affect them alike."""
    for _ in range(warmup):
        for f in fns:
            f()
    times: List[List[float]] = [[] for _ in fns]
    for _ in range(repeat):
        for i, f in enumerate(fns):
            t = time.perf_counter()
            f()
            times[i].append(time.perf_counter() - t)
    return [statistics.median(t) for t in times]


def print_table(headers: Sequence[str], rows: Sequence[Sequence[object]], file=sys.stdout) -> None:
    """Prints a GitHub-flavoured Markdown table."""

    def fmt(v: object) -> str:
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    cells = [[fmt(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths)) + " |", file=file)
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|", file=file)
    for r in cells:
        print("| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |", file=file)
