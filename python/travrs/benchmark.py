"""Timing both pipelines, stage by stage, beside the libraries a user would
otherwise pick (``travrs bench``; the scripts in ``benches/`` use the timing
helpers too).

Frames are rendered by :mod:`travrs.synth` (no data needed) at the papers'
sizes: 160×120 (the generative paper's) and 640×480 for the generative
model; 480×480 (the TARTS authors' input size) and 640×480 for TARTS.
Calls are timed round-robin in one process (:func:`interleaved_times`) and
medians reported, so that load drifts on a shared machine hit every
contender alike. Wall-clock times are never test assertions.
"""

from __future__ import annotations

import statistics
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["median_time", "interleaved_times", "blocked_times", "synthetic_frames", "generative_stages", "tarts_stages",
           "superpixel_peers", "run_all"]

GEN_SIZES: Tuple[Tuple[int, int], ...] = ((160, 120), (640, 480))
TARTS_SIZES: Tuple[Tuple[int, int], ...] = ((480, 480), (640, 480))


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


def blocked_times(fns: Sequence[Callable[[], object]], block: int = 5, rounds: int = 4) -> List[float]:
    """Median times of several functions each called ``block`` times in a
    row (as a video loop calls a kernel, frame after frame), the blocks
    taken round-robin ``rounds`` times so that load drifts affect them
    alike. The first call of each block is not timed: it pays for what the
    other functions left in the caches and the thread pools, which
    :func:`interleaved_times` measures instead."""
    times: List[List[float]] = [[] for _ in fns]
    for _ in range(rounds):
        for i, f in enumerate(fns):
            f()
            for _ in range(block):
                t = time.perf_counter()
                f()
                times[i].append(time.perf_counter() - t)
    return [statistics.median(t) for t in times]


def synthetic_frames(size: Tuple[int, int], count: int = 3, seed: int = 0) -> Tuple[List[np.ndarray], np.ndarray]:
    """``count`` frames of the built-in drive at ``size = (W, H)``, spread
    over its first 10 m, and the drive's reference image."""
    from . import synth

    w, h = size
    seq = synth.default_sequence(101, width=w, height=h, seed=seed)
    idx = np.linspace(0, 100, count).round().astype(int)
    frames: List[Any] = [seq[int(i)] for i in idx]
    return [f.image for f in frames], seq.reference_image()


def _cycle(frames: Sequence[np.ndarray]) -> Callable[[], np.ndarray]:
    state = {"i": 0}

    def nxt() -> np.ndarray:
        f = frames[state["i"] % len(frames)]
        state["i"] += 1
        return f

    return nxt


def generative_stages(size: Tuple[int, int], repeat: int) -> Dict[str, Any]:
    """Per-stage medians (ms) of ``GenerativeSegmenter.segment`` (single-image
    mode, paper defaults) at ``size``."""
    from . import GenerativeSegmenter

    frames, _ = synthetic_frames(size)
    seg = GenerativeSegmenter()
    nxt = _cycle(frames)
    runs: List[Dict[str, float]] = []
    for _ in range(2):
        seg.segment(nxt())
    for _ in range(repeat):
        runs.append(seg.segment(nxt()).timings)
    keys = ("superpixels", "descriptors", "cues", "em", "paint", "total")
    return {k: 1e3 * statistics.median(r[k] for r in runs) for k in keys}


def tarts_stages(size: Tuple[int, int], repeat: int) -> Dict[str, Any]:
    """Per-stage medians (ms) of TARTS with the ``HandcraftedBackbone``:
    the backbone, then the one Rust call (SLIC, alignment, similarity,
    threshold, paint) at ``size``."""
    from . import HandcraftedBackbone, PrototypeSegmenter

    frames, ref = synthetic_frames(size)
    bb = HandcraftedBackbone(16)
    seg = PrototypeSegmenter(bb, ref)
    nxt = _cycle(frames)
    runs: List[Dict[str, float]] = []
    bbt: List[float] = []
    tot: List[float] = []
    for _ in range(2):
        seg.segment(nxt())
    for _ in range(repeat):
        f = nxt()
        t = time.perf_counter()
        bb(f)
        bbt.append(time.perf_counter() - t)
        t = time.perf_counter()
        r = seg.segment(f)
        tot.append(time.perf_counter() - t)
        runs.append(r.times)
    out = {"backbone": 1e3 * statistics.median(bbt)}
    for k in ("slic", "alignment", "similarity", "threshold", "paint"):
        out[k] = 1e3 * statistics.median(r.get(k, 0.0) for r in runs)
    out["total"] = 1e3 * statistics.median(tot)
    return out


def _ximgproc() -> Any:
    """OpenCV's contrib module ``cv2.ximgproc``: ImportError without
    OpenCV, AttributeError without the contrib modules (plain
    opencv-python). Typed Any, as plain OpenCV's stubs have no ximgproc."""
    import cv2

    return getattr(cv2, "ximgproc")  # noqa: B009 - an attribute only some builds (and their stubs) have


def _peers_slic(K: int, compactness: float) -> Dict[str, Optional[Callable[[np.ndarray], Any]]]:
    from . import slic

    peers: Dict[str, Optional[Callable[[np.ndarray], Any]]] = {"travrs.slic": lambda im: slic(im, K, compactness)}
    try:
        from fast_slic.avx2 import SlicAvx2

        peers["fast-slic (AVX2)"] = lambda im: SlicAvx2(num_components=K, compactness=compactness).iterate(im)
    except ImportError:
        peers["fast-slic (AVX2)"] = None
    try:
        from skimage.segmentation import slic as sk_slic

        peers["scikit-image slic"] = lambda im: sk_slic(im, n_segments=K, compactness=compactness, start_label=0)
    except ImportError:
        peers["scikit-image slic"] = None
    try:
        import cv2

        ximgproc = _ximgproc()
        ximgproc.createSuperpixelSLIC  # noqa: B018 - contrib present?

        def cv_slic(im: np.ndarray) -> Any:
            region = max(4, int(round(np.sqrt(im.shape[0] * im.shape[1] / K))))
            s = ximgproc.createSuperpixelSLIC(cv2.cvtColor(im, cv2.COLOR_RGB2LAB), ximgproc.SLIC,
                                              region, float(compactness))
            s.iterate(10)
            s.enforceLabelConnectivity()
            return s.getLabels()

        peers["OpenCV ximgproc SLIC"] = cv_slic
    except (ImportError, AttributeError):
        peers["OpenCV ximgproc SLIC"] = None
    return peers


def _peers_fh() -> Dict[str, Optional[Callable[[np.ndarray], Any]]]:
    from . import felzenszwalb

    peers: Dict[str, Optional[Callable[[np.ndarray], Any]]] = {
        "travrs.felzenszwalb": lambda im: felzenszwalb(im, sigma=0.5, k=100, min_size=100)}
    try:
        from skimage.segmentation import felzenszwalb as sk_fh

        peers["scikit-image felzenszwalb"] = lambda im: sk_fh(im, scale=100, sigma=0.5, min_size=100)
    except ImportError:
        peers["scikit-image felzenszwalb"] = None
    try:
        gs = _ximgproc().segmentation.createGraphSegmentation(sigma=0.5, k=100, min_size=100)
        peers["OpenCV ximgproc graph segmentation"] = lambda im: gs.processImage(im)
    except (ImportError, AttributeError):
        peers["OpenCV ximgproc graph segmentation"] = None
    return peers


def superpixel_peers(kind: str, size: Tuple[int, int], repeat: int) -> List[Tuple[str, float, float]]:
    """``(name, ms, ratio to travrs)`` for the superpixel step alone: SLIC
    (K = 400, compactness 30) or Felzenszwalb (σ = 0.5, k = 100, min 100),
    travrs and each installed peer, timed round-robin. A peer that is not
    installed gets NaN."""
    frames, _ = synthetic_frames(size, count=1)
    im = np.ascontiguousarray(frames[0])
    peers = _peers_slic(400, 30.0) if kind == "slic" else _peers_fh()
    names = [n for n, f in peers.items() if f is not None]
    fns = [(lambda f=peers[n]: f(im)) for n in names]
    t = interleaved_times(fns, repeat=repeat, warmup=1)
    ours = t[0]
    rows = [(n, 1e3 * ti, ti / ours) for n, ti in zip(names, t)]
    rows += [(n, float("nan"), float("nan")) for n, f in peers.items() if f is None]
    return rows


def run_all(repeat: int = 10, quick: bool = False, progress: Callable[[str], None] = lambda s: None) -> Dict[str, Any]:
    """Every table of ``travrs bench``: per-stage timings of both pipelines
    and the superpixel step beside its peers. ``quick``: one small size and
    few repeats (a smoke run)."""
    gen_sizes = ((160, 120),) if quick else GEN_SIZES
    tarts_sizes = ((160, 160),) if quick else TARTS_SIZES
    out: Dict[str, Any] = {"repeat": repeat, "generative": {}, "tarts": {}, "felzenszwalb": {}, "slic": {}}
    for s in gen_sizes:
        progress(f"generative {s[0]}×{s[1]}")
        out["generative"][f"{s[0]}x{s[1]}"] = generative_stages(s, repeat)
        out["felzenszwalb"][f"{s[0]}x{s[1]}"] = superpixel_peers("felzenszwalb", s, repeat)
    for s in tarts_sizes:
        progress(f"TARTS {s[0]}×{s[1]}")
        out["tarts"][f"{s[0]}x{s[1]}"] = tarts_stages(s, repeat)
        out["slic"][f"{s[0]}x{s[1]}"] = superpixel_peers("slic", s, repeat)
    return out
