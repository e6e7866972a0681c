"""Helpers of the concurrency tests: distinct images, calls run from several
Python threads at once with timeouts (a hang fails the test instead of
hanging the run), and an exact comparison of results."""

from __future__ import annotations

import dataclasses
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Callable, List, Sequence

import numpy as np

#: Seconds any one future may take before the test counts it as hung.
TIMEOUT = 60.0
#: Python threads calling at once.
WORKERS = 6
#: Result fields that hold wall-clock timings (never compared).
TIMING_KEYS = frozenset({"timings", "times"})


def textured(seed: int, h: int, w: int, grey: bool = False) -> np.ndarray:
    """A ``h×w×3`` (or ``h×w``) uint8 image of smooth blobs and noise, a
    different one for each seed: each thread's own input, so that a mix-up
    of buffers between concurrent calls shows in the results."""
    rng = np.random.default_rng(seed)
    ch = 1 if grey else 3
    coarse = rng.uniform(0, 255, (h // 16 + 2, w // 16 + 2, ch))
    ys = np.linspace(0, coarse.shape[0] - 1.001, h)
    xs = np.linspace(0, coarse.shape[1] - 1.001, w)
    y0, x0 = ys.astype(int), xs.astype(int)
    fy, fx = (ys - y0)[:, None, None], (xs - x0)[None, :, None]
    c = coarse
    img = (c[y0][:, x0] * (1 - fy) * (1 - fx) + c[y0 + 1][:, x0] * fy * (1 - fx)
           + c[y0][:, x0 + 1] * (1 - fy) * fx + c[y0 + 1][:, x0 + 1] * fy * fx)
    img = img + rng.normal(0, 12, img.shape)
    out = np.clip(img, 0, 255).astype(np.uint8)
    return out[..., 0].copy() if grey else out


def run_threads(calls: Sequence[Callable[[], Any]], workers: int = WORKERS) -> List[Any]:
    """Runs every call on a pool of ``workers`` Python threads, all started
    together (a barrier) so that the calls overlap; returns the results in
    the calls' order. A call that raises re-raises here; one that takes
    longer than ``TIMEOUT`` fails the test (its thread is left behind)."""
    n = min(workers, len(calls))
    start = threading.Barrier(n)

    def together(call: Callable[[], Any]) -> Any:
        start.wait(TIMEOUT)
        return call()

    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        # The first `n` calls each get a thread of their own and wait for
        # one another; the rest follow as threads come free.
        futures = [pool.submit(together, c) if i < n else pool.submit(c) for i, c in enumerate(calls)]
        return [f.result(timeout=TIMEOUT) for f in futures]
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def assert_same(got: Any, want: Any, where: str = "result") -> None:
    """``got`` equals ``want`` exactly: arrays bit for bit (NaN equal to
    NaN), dicts and dataclasses field by field (timings left out)."""
    if dataclasses.is_dataclass(want) and not isinstance(want, type):
        assert type(got) is type(want), f"{where}: {type(got).__name__} != {type(want).__name__}"
        got, want = dataclasses.asdict(got), dataclasses.asdict(want)
    if isinstance(want, dict):
        assert isinstance(got, dict) and set(got) == set(want), f"{where}: keys {sorted(got)} != {sorted(want)}"
        for k in want:
            if k not in TIMING_KEYS:
                assert_same(got[k], want[k], f"{where}[{k!r}]")
    elif isinstance(want, (list, tuple)):
        assert isinstance(got, (list, tuple)) and len(got) == len(want), f"{where}: {got!r} != {want!r}"
        for i, (g, w) in enumerate(zip(got, want)):
            assert_same(g, w, f"{where}[{i}]")
    elif isinstance(want, np.ndarray):
        assert isinstance(got, np.ndarray), f"{where}: {type(got).__name__} is not an array"
        assert got.dtype == want.dtype and got.shape == want.shape, (
            f"{where}: {got.dtype}{got.shape} != {want.dtype}{want.shape}")
        same = np.array_equal(got, want, equal_nan=want.dtype.kind in "fc")
        assert same, f"{where}: differs in {int(np.sum(got != want))} of {want.size} values"
    elif isinstance(want, float) and np.isnan(want):
        assert isinstance(got, float) and np.isnan(got), f"{where}: {got!r} != nan"
    else:
        assert got == want, f"{where}: {got!r} != {want!r}"
