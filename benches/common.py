"""Helpers shared by the benchmark scripts: timing, data, tables.

Benchmarks compare travrs with the library a user would otherwise pick, in
one process, on the same inputs, and print medians and ratios. They are
never tests: wall-clock times on shared machines are noisy.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Optional, Sequence

# The timing helpers live in the package (travrs bench uses them too).
from travrs.benchmark import blocked_times, interleaved_times, median_time  # noqa: F401

ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Optional[Path]:
    """The evaluation data: $TRAVRS_DATA, else ../shared/data beside the checkout."""
    env = os.environ.get("TRAVRS_DATA")
    for c in ([Path(env)] if env else []) + [ROOT.parent / "shared" / "data"]:
        if c.is_dir():
            return c
    return None


def print_table(headers: Sequence[str], rows: Sequence[Sequence[object]], file=sys.stdout) -> None:
    """Prints a GitHub-flavoured Markdown table."""

    from travrs.report import format_table

    print(format_table(headers, rows), file=file)
