"""The generative traversability model (Sapienza & Camilleri).

A *safe window* at the bottom of the image is assumed traversable. Every
superpixel's six feature histograms (Table 1: hue, saturation, an
illumination-invariant channel, gradient magnitude and orientation, LBP) are
compared with the window's by the G-statistic; the resulting cues are modelled
per class by truncated exponentials (eq. 5-6) combined by naive Bayes with a
row prior (eq. 1-4), and the model is fitted to each image by EM (eq. 7-8).

``GenerativeSegmenter`` runs the whole pipeline in one call per frame (Rust,
buffers kept between frames); the stages are also available alone:
``descriptor_bins``, ``superpixel_histograms``, ``g_statistic``,
``traversability_cues``, ``row_prior``, ``fit_generative_model``,
``generative_log_ratio`` and ``paint_superpixels``.

See ``docs/generative.md`` for the model as implemented and every choice the
paper leaves open.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from . import _args, _core

__all__ = ["CUES", "GenerativeResult", "GenerativeSegmenter", "paper_safe_window"]

#: The six traversability cues of Table 1, in the columns' order.
CUES: Tuple[str, ...] = (
    "hue",
    "saturation",
    "illumination",
    "gradient_magnitude",
    "gradient_orientation",
    "lbp",
)

_SUPERPIXELS = ("felzenszwalb", "slic")
_POST_FILTERS = (None, "morphology")
# Counts the Rust side stores as 64-bit integers.
_MAX_COUNT = 2**63 - 1


def paper_safe_window(height: int, width: int) -> Tuple[int, int, int, int]:
    """The paper's safe window ``(x, y, width, height)`` for an image size:
    ``W/3`` wide, ``H/8`` high, top-left corner at ``(W/3, H - H/7)``
    (integer division; §3, Table 2).

    Raises:
        TypeError: ``height`` or ``width`` not an integer.
        ValueError: an image smaller than 8 rows or 3 columns.
    """
    height = _args.integer("height", height)
    width = _args.integer("width", width)
    if height < 8 or width < 3:
        raise ValueError(f"image: expected at least 3 columns and 8 rows for the safe window, got {height}x{width}")
    return (width // 3, height - height // 7, width // 3, height // 8)


@dataclass
class GenerativeResult:
    """One frame's result of ``GenerativeSegmenter.segment``.

    Attributes:
        mask: ``H×W`` bool, the MAP decision (eq. 2): traversable where the
            log posterior ratio is ≥ 0 (after the optional post-filter).
        probability: ``H×W`` float32, posterior of "traversable" (eq. 1).
        log_ratio: ``H×W`` float32, ``ln P(θ₁|x) − ln P(θ₂|x)``: sweep a
            threshold on it for ROC curves (the paper's Fig. 6). Always finite.
        labels: ``H×W`` int32 superpixel labels.
        cues: ``n×6`` float64 cue matrix ``X`` (G-statistics, columns ``CUES``).
        params: the fitted model and what EM did: ``rates`` (6×2, ``[α₁, α₂]``
            with eq. 5-6's signs), ``g_max`` (6), ``lambda``, ``iterations``,
            ``converged``, ``active`` (cues used), ``cues`` (names),
            ``outcome`` (``"fitted"``, ``"all_traversable"`` or
            ``"no_superpixels"``) and ``reasons`` (list of str: every decision
            taken on degenerate data, empty when none).
        safe_window: ``(x, y, width, height)`` of the window used.
        sizes: ``n`` superpixel sizes in pixels.
        rows: ``n`` superpixel mean rows from the bottom (``C`` of eq. 3-4).
        superpixel_log_ratio: ``n`` per-superpixel log posterior ratios.
        timings: seconds per stage: ``superpixels``, ``descriptors``,
            ``cues``, ``em``, ``paint``, ``post_filter``, ``total``.
    """

    mask: np.ndarray
    probability: np.ndarray
    log_ratio: np.ndarray
    labels: np.ndarray
    cues: np.ndarray
    params: Dict[str, Any]
    safe_window: Tuple[int, int, int, int]
    sizes: np.ndarray
    rows: np.ndarray
    superpixel_log_ratio: np.ndarray
    timings: Dict[str, float] = field(default_factory=dict)

    @property
    def superpixel_probability(self) -> np.ndarray:
        """Per-superpixel posterior of "traversable"."""
        with np.errstate(over="ignore"):
            return 1.0 / (1.0 + np.exp(-self.superpixel_log_ratio))


class GenerativeSegmenter:
    """Traversable-ground segmentation with the generative model of Sapienza &
    Camilleri (safe window, superpixel histograms, G-statistic, truncated
    exponential mixture fitted by EM).

    Defaults are the paper's: Felzenszwalb superpixels with σ = 0.5, k = 100,
    min = 100; the safe window ``W/3 × H/8`` with top-left corner
    ``(W/3, H − H/7)``; all six cues; at most 10 EM iterations. Two defaults
    are documented departures (``docs/generative.md``): exact
    maximum-likelihood rates under truncation (``truncation="paper"`` gives
    the printed eq. 8 step) and a non-traversable rate of either sign
    (``obstacle_rate="increasing"`` restores eq. 6's α₂ > 0).

    Args:
        cues: names of the cues to use (subset of ``CUES``; default all).
        superpixels: ``"felzenszwalb"`` (default) or ``"slic"``.
        sigma, k, min_size: Felzenszwalb's parameters (0.5, 100, 100).
        grey: Felzenszwalb on the luma instead of the colour image (the
            authors' setting; default colour, the original algorithm).
        n_segments, compactness: SLIC's parameters (400, 30).
        safe_window: ``(x, y, width, height)`` in pixels, or None for the
            paper's window of each frame's size.
        init: ``"fixed"`` (default: the safe-window start, a first M-step
            with the window's pixels as the traversable class), ``"uniform"``
            (uniform likelihoods: the first E-step is the row prior's) or
            ``"random"`` (the paper's §3.1.2 draws of the rates in
            [0.01, 10.01] on each cue's scale, from ``seed``; each frame
            draws anew; g_max is always the data's maximum).
        seed: seed of the random initialisation.
        truncation: ``"mle"`` or ``"paper"``.
        obstacle_rate: ``"free"`` or ``"increasing"``; applies to
            ``truncation="mle"`` only: the printed eq. 8 step always gives
            α₂ > 0, whichever is named.
        max_iter: most EM iterations per frame (10).
        tol: convergence threshold on the relative change of the rates.
        floor: floor of the G-statistic (the authors' 1e-6).
        temporal: video mode (§3.2): carry the fitted parameters from frame
            to frame and take ``temporal_steps`` EM steps per frame; the first
            frame (and the first after ``reset()``) is fitted fully.
        temporal_steps: EM steps per frame in video mode (1).
        post_filter: None (default) or ``"morphology"``: the authors' clean-up
            of the mask, a closing (dilation then erosion) followed by a
            median filter, with square kernels of ``post_filter_size``.
        post_filter_size: odd kernel size of the post-filter (5).

    Threads: a segmenter may be shared. Each call (``segment``, a batch of
    ``segment_sequence``, ``reset``, ``state``) runs whole, and a call made
    while another thread's runs on the same segmenter waits for it (the GIL
    released), so results are those of some sequential order of the calls:
    exactly the sequential ones unless ``temporal=True`` or
    ``init="random"``, whose frames depend on the frames before. Calls on
    one segmenter never run in parallel: for throughput, use one segmenter
    per thread (or ``segment_sequence``), and in video mode one per camera.

    Raises:
        TypeError: a value of the wrong kind (a float for an integer, a
            string for a number or a flag, a lone string for ``cues``).
        ValueError: an unknown option or a value out of range.
    """

    def __init__(
        self,
        *,
        cues: Optional[Sequence[str]] = None,
        superpixels: str = "felzenszwalb",
        sigma: float = 0.5,
        k: float = 100.0,
        min_size: int = 100,
        grey: bool = False,
        n_segments: int = 400,
        compactness: float = 30.0,
        safe_window: Optional[Tuple[int, int, int, int]] = None,
        init: str = "fixed",
        seed: int = 0,
        truncation: str = "mle",
        obstacle_rate: str = "free",
        max_iter: int = 10,
        tol: float = 1e-3,
        floor: float = 1e-6,
        temporal: bool = False,
        temporal_steps: int = 1,
        post_filter: Optional[str] = None,
        post_filter_size: int = 5,
    ) -> None:
        _args.choice("superpixels", superpixels, _SUPERPIXELS)
        _args.choice("post_filter", post_filter, _POST_FILTERS)
        post_filter_size = _args.integer("post_filter_size", post_filter_size, 1, _MAX_COUNT)
        if post_filter_size % 2 == 0:
            raise ValueError(f"post_filter_size: expected an odd integer >= 1, got {post_filter_size!r}")
        cue_list = list(CUES) if cues is None else list(_args.names("cues", cues))
        if len(set(cue_list)) != len(cue_list):  # a slip (the model uses each cue once), likely another cue meant
            twice = sorted({c for c in cue_list if cue_list.count(c) > 1})
            raise ValueError(f"cues: each cue at most once, got {', '.join(twice)} more than once")
        self._params: Dict[str, Any] = dict(
            cues=tuple(cue_list),
            superpixels=superpixels,
            sigma=_args.real("sigma", sigma, lo=0.0),
            k=_args.positive("k", k),
            min_size=_args.integer("min_size", min_size, 0, _MAX_COUNT),
            grey=_args.flag("grey", grey),
            n_segments=_args.integer("n_segments", n_segments, 1, _MAX_COUNT),
            compactness=_args.positive("compactness", compactness),
            safe_window=None if safe_window is None else _args.int_tuple("safe_window", safe_window, 4),
            init=init,
            seed=_args.integer("seed", seed, 0, 2**64 - 1),
            truncation=truncation,
            obstacle_rate=obstacle_rate,
            max_iter=_args.integer("max_iter", max_iter, 0, _MAX_COUNT),
            tol=_args.real("tol", tol, lo=0.0),
            floor=_args.real("floor", floor, lo=0.0, lo_open=True, hi=1.0, hi_open=True),
            temporal=_args.flag("temporal", temporal),
            temporal_steps=_args.integer("temporal_steps", temporal_steps, 1, _MAX_COUNT),
            post_filter=post_filter,
            post_filter_size=post_filter_size,
        )
        p = self._params
        fused = superpixels == "felzenszwalb"
        self._pipeline = _core.GenerativePipeline(
            cues=cue_list,
            safe_window=p["safe_window"],
            floor=p["floor"],
            max_iter=p["max_iter"],
            tol=p["tol"],
            truncation=truncation,
            obstacle_rate=obstacle_rate,
            init=init,
            seed=p["seed"],
            temporal=p["temporal"],
            temporal_steps=p["temporal_steps"],
            **(dict(sigma=p["sigma"], k=p["k"], min_size=p["min_size"], grey=p["grey"]) if fused else {}),
        )
        self._fused = fused

    @property
    def params(self) -> Dict[str, Any]:
        """The segmenter's parameters (a copy)."""
        return dict(self._params)

    @property
    def state(self) -> Optional[Dict[str, Any]]:
        """The parameters carried to the next frame in temporal mode
        (``rates``, ``g_max``, ``lambda``), or None."""
        s = self._pipeline.state
        if s is None:
            return None
        rates, g_max, lam = s
        return {"rates": rates, "g_max": g_max, "lambda": lam}

    def reset(self) -> None:
        """Starts over: forgets the carried parameters (temporal mode) and
        restarts the random initialisation from its seed."""
        self._pipeline.reset()

    def superpixels(self, image: np.ndarray) -> np.ndarray:
        """The ``H×W`` int32 superpixel labels this segmenter uses."""
        p = self._params
        if p["superpixels"] == "felzenszwalb":
            fn = getattr(_core, "felzenszwalb", None)
            if fn is None:  # pragma: no cover - until travrs.felzenszwalb lands
                raise RuntimeError("superpixels: travrs.felzenszwalb is not available in this build; pass labels")
            return np.asarray(fn(image, sigma=p["sigma"], k=p["k"], min_size=p["min_size"], grey=p["grey"]), dtype=np.int32)
        fn = getattr(_core, "slic", None)
        if fn is None:  # pragma: no cover - until travrs.slic lands
            raise RuntimeError("superpixels: travrs.slic is not available in this build; pass labels")
        return np.asarray(fn(image, n_segments=p["n_segments"], compactness=p["compactness"]), dtype=np.int32)

    def segment(self, image: np.ndarray, labels: Optional[np.ndarray] = None) -> GenerativeResult:
        """Segments one frame.

        Args:
            image: ``H×W×3`` uint8 RGB (or ``H×W`` grey, read as R = G = B:
                the colour cues are then constant and left out).
            labels: optional ``H×W`` integer superpixel labels to use instead
                of the segmenter's own (negative: no superpixel).

        Returns:
            A ``GenerativeResult``.

        Raises:
            TypeError: image not a uint8 array; labels not integer.
            ValueError: wrong shapes; an image too small for the safe window
                (fewer than 3 columns or 8 rows) or a safe window outside it.
            MemoryError: an image too large for the memory available (about
                120 bytes a pixel with the Felzenszwalb superpixels, 70 with
                given labels); the message names the buffer and its size.
                The process is not harmed and the segmenter stays usable.
        """
        t0 = time.perf_counter()
        if labels is None and self._fused:
            # One call: the superpixels are computed in Rust.
            r = self._pipeline.run(image)
            lab = r["labels"]
        else:
            if labels is None:
                lab = self.superpixels(image)
            else:
                # The pipeline reads any integer dtype and layout, and rejects
                # values outside int32 (an astype here would wrap them).
                lab = np.asarray(labels)
            t_sp = time.perf_counter() - t0 if labels is None else 0.0
            r = self._pipeline.run(image, lab, t_sp)
            if lab.dtype != np.int32:
                lab = lab.astype(np.int32)  # the values fit: the pipeline checked them
        result = self._result(r, lab)
        result.timings["total"] = time.perf_counter() - t0
        return result

    def segment_sequence(self, frames: Iterable[np.ndarray], batch_size: Optional[int] = None) -> Iterator[GenerativeResult]:
        """Segments a sequence of frames in order, faster than one
        ``segment`` call per frame on a machine with several cores.

        The frames are taken ``batch_size`` at a time; within a batch the
        work that does not depend on other frames (superpixels, descriptors,
        cues) runs in parallel, one frame per thread, and EM, the posterior
        and the painting then run frame after frame. The results, and the
        parameters carried in temporal mode, are exactly those of calling
        ``segment`` on each frame in turn (tested); only the throughput
        differs. With SLIC superpixels the frames are segmented one by one.

        Args:
            frames: any iterable of images, as ``segment`` takes (a list, or
                a generator that decodes a video: it is read one batch
                ahead).
            batch_size: frames per batch (default: 4 per thread); a batch's
                results are held in memory together.

        Yields:
            One ``GenerativeResult`` per frame, in order. Its
            ``timings["total"]`` is the sum of the frame's own stage times
            (frames overlap in time, so their wall times do not add up).

        Raises:
            ValueError: a ``batch_size`` that is not an integer >= 1 (at
                the call).
            ValueError, TypeError, MemoryError: as ``segment``, naming the frame
                (``images[i]``, its index in the batch), when the iteration
                reaches it; the frames before it have been yielded and their
                state carried.
        """
        if batch_size is None:
            batch_size = 4 * max(1, _core.get_num_threads())
        if not isinstance(batch_size, (int, np.integer)) or isinstance(batch_size, bool) or batch_size < 1:
            raise ValueError(f"batch_size: expected an integer >= 1, got {batch_size!r}")
        # Checked here, when called; the frames are read as the results are.
        return self._sequence(frames, int(batch_size))

    def _sequence(self, frames: Iterable[np.ndarray], batch_size: int) -> Iterator[GenerativeResult]:
        if not self._fused:
            for f in frames:
                yield self.segment(f)
            return
        batch: List[np.ndarray] = []
        for f in frames:
            batch.append(f)
            if len(batch) == batch_size:
                yield from self._run_batch(batch)
                batch = []
        if batch:
            yield from self._run_batch(batch)

    def _run_batch(self, batch: List[np.ndarray]) -> List[GenerativeResult]:
        out = []
        for r in self._pipeline.run_batch(batch):
            result = self._result(r, r["labels"])
            result.timings["total"] = sum(result.timings.values())
            out.append(result)
        return out

    def _result(self, r: Dict[str, Any], lab: np.ndarray) -> GenerativeResult:
        """A GenerativeResult from the pipeline's dict (post-filter applied;
        ``timings["total"]`` is for the caller to set)."""
        t1 = time.perf_counter()
        mask = r["mask"]
        if self._params["post_filter"] == "morphology":
            mask = _morphology(mask, self._params["post_filter_size"])
        timings = {k: v for k, v in r["timings"].items() if k != "total"}
        timings["post_filter"] = time.perf_counter() - t1
        params = {
            "rates": r["rates"],
            "g_max": r["g_max"],
            "lambda": r["lambda"],
            "iterations": r["iterations"],
            "converged": r["converged"],
            "active": [c for c, a in zip(CUES, r["active"]) if a],
            "cues": list(self._params["cues"]),
            "outcome": r["outcome"],
            "reasons": list(r["reasons"]),
        }
        return GenerativeResult(
            mask=mask,
            probability=r["probability"],
            log_ratio=r["log_ratio"],
            labels=lab,
            cues=r["cues"],
            params=params,
            safe_window=tuple(r["safe_window"]),
            sizes=r["sizes"],
            rows=r["rows"],
            superpixel_log_ratio=r["superpixel_log_ratio"],
            timings=timings,
        )

    def __repr__(self) -> str:
        p = self._params
        keys = ("superpixels", "init", "truncation", "obstacle_rate", "temporal")
        return "GenerativeSegmenter(" + ", ".join(f"{k}={p[k]!r}" for k in keys) + ")"


def _morphology(mask: np.ndarray, size: int) -> np.ndarray:
    """Closing then median filter of a bool mask (square kernels)."""
    import cv2

    m = mask.astype(np.uint8) * 255
    kernel = np.ones((size, size), np.uint8)
    closed = cv2.morphologyEx(m, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    return np.asarray(cv2.medianBlur(closed, size)) > 127

