"""Result tables and files: Markdown tables for the terminal and the docs,
and JSON / CSV files written atomically (``travrs.io``)."""

from __future__ import annotations

import csv
import io as _io
import json
import math
import numbers
from pathlib import Path
from typing import Any, Dict, List, Mapping, Sequence, Union

from .io import PartFile, write_text_atomic

__all__ = ["format_table", "write_json", "write_csv", "CsvRowWriter", "jsonable"]


def _plain(v: Any) -> Any:
    """A NumPy (or other) integer or real scalar as a Python int or float."""
    if isinstance(v, numbers.Integral) and not isinstance(v, (int, bool)):
        return int(v)
    if isinstance(v, numbers.Real) and not isinstance(v, (int, float)):
        return float(v)
    return v


def _check_rows(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> List[List[Any]]:
    """``rows`` as lists, each of one cell per header (else ``ValueError``)."""
    out = [list(r) for r in rows]
    for i, r in enumerate(out):
        if len(r) != len(headers):
            raise ValueError(f"rows[{i}]: expected {len(headers)} cells (one per header), got {len(r)}")
    return out


def _cell(v: Any) -> str:
    v = _plain(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        short = f"{v:.3g}"  # 3 significant digits; 999.5 rounds to "1e+03", which is 1000
        return short if "e" not in short or abs(v) < 1 else f"{v:.0f}"
    return str(v)


def format_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table, columns padded to line up
    (floats with 3 significant digits, non-finite as "–"; NumPy scalars
    like Python ones). Every row has one cell per header."""
    rows = _check_rows(headers, rows)
    cells = [[_cell(c) for c in r] for r in rows]
    widths = [max([len(h)] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]
    lines = ["| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |" for r in cells]
    return "\n".join(lines)


def jsonable(obj: Any) -> Any:
    """``obj`` with NumPy scalars and arrays, tuples and paths turned into
    JSON types; NaN and infinities become None (JSON has neither)."""
    import numpy as np

    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path: Union[str, Path], obj: Any) -> Path:
    """Writes ``jsonable(obj)`` as indented JSON, atomically."""
    return write_text_atomic(path, json.dumps(jsonable(obj), indent=2, ensure_ascii=False) + "\n")


def write_csv(path: Union[str, Path], headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> Path:
    """Writes a CSV file (comma-separated, a header line), atomically.
    Every row has one cell per header; a non-finite float (Python or NumPy)
    is an empty cell."""
    rows = _check_rows(headers, rows)
    buf = _io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(list(headers))
    for r in rows:
        w.writerow(_csv_cells(r))
    return write_text_atomic(path, buf.getvalue())


def _csv_cells(row: Sequence[Any]) -> List[Any]:
    """A row's cells as the CSV files hold them: a non-finite float is empty."""
    return [("" if (isinstance(_plain(c), float) and not math.isfinite(c)) else c) for c in row]


class CsvRowWriter:
    """A CSV file like :func:`write_csv`'s, written row by row as results
    come (a run of hours keeps no rows in memory) under a temporary name in
    its folder, and renamed into place by ``close()``; ``close(False)``, or
    leaving a ``with`` block by an exception, deletes it instead, so that a
    failed run leaves no half-written file.

    Args:
        path: the file to write (its folder is made if missing).
        headers: the column names; every row has one cell per header.
    """

    def __init__(self, path: Union[str, Path], headers: Sequence[str]) -> None:
        self.path = Path(path)
        self.headers = list(headers)
        self._part = PartFile(self.path)
        try:
            self._file = open(self._part.tmp, "w", newline="", encoding="utf-8")
        except BaseException:
            self._part.finish(False)
            raise
        self._csv = csv.writer(self._file, lineterminator="\n")
        self._csv.writerow(self.headers)
        self.rows = 0

    def write(self, row: Sequence[Any]) -> None:
        """Appends one row (``ValueError`` unless it has one cell per header)."""
        (row,) = _check_rows(self.headers, [row])
        self._csv.writerow(_csv_cells(row))
        # On disk at once: a run killed outright (power, SIGKILL) leaves its
        # rows so far in the part file, and nothing waits in a buffer.
        self._file.flush()
        self.rows += 1

    def close(self, ok: bool = True) -> Path:
        """Renames the file into place (``ok``) or deletes it; returns its path."""
        return self._part.finish(ok, self._file.close)  # a file that cannot be flushed is deleted

    def __enter__(self) -> "CsvRowWriter":
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(exc_type is None)


def records_table(records: List[Dict[str, Any]], keys: Sequence[str]) -> List[List[Any]]:
    """Rows of ``records`` restricted to ``keys`` (missing values as "")."""
    return [[r.get(k, "") for k in keys] for r in records]


__all__ += ["records_table"]
