"""TARTS segmentation inference: a reference prototype matched to superpixels.

:class:`PrototypeSegmenter` implements TARTS (Shi & Zeng 2026) §3.3–3.4 and
the EMA step of §3.5.2: features of a reference image are averaged into a
prototype (eq. 2); each frame is cut into SLIC superpixels, each superpixel
takes a feature from the backbone's patch grid (coverage rule, §3.4.1),
scores its cosine similarity to the prototype, the scores are min–max
normalised and thresholded by valley-emphasis Otsu (§3.4.2). Everything after
the backbone is one Rust call per frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _args, _core
from ._locking import Locked
from .backbones import check_image

__all__ = ["PrototypeSegmenter", "PrototypeResult", "THRESHOLDS", "ALIGNMENTS", "WEIGHTINGS"]

#: Threshold strategies (TARTS Table 3; "valley-code" is the authors' code form).
THRESHOLDS = ("valley", "otsu", "mean", "median", "valley-code")
#: Feature–superpixel alignment strategies (TARTS Table 4; "code" is the authors' code rule).
ALIGNMENTS = ("coverage", "code", "bilinear")
#: Weights of the threshold statistics.
WEIGHTINGS = ("superpixel", "pixel")

Backbone = Callable[[np.ndarray], np.ndarray]


@dataclass
class PrototypeResult:
    """One segmented frame.

    Attributes:
        mask: ``H×W`` bool, True where traversable.
        similarity: ``H×W`` float32 in ``[0, 1]``: the min–max normalised
            cosine similarity of each pixel's superpixel.
        labels: ``H×W`` int32 superpixels.
        features: ``h×w×D`` float32, the backbone's patch grid of this frame
            (kept for the online adaptation of §3.5).
        threshold: ``τ`` on the normalised scale.
        contrast: False when all superpixels scored the same ("target
            absent"): then the mask is empty, similarity 0 and ``τ = 1``.
        scores: normalised score per superpixel label.
        cosine: raw cosine similarity per superpixel label.
        times: seconds per stage of the Rust call (``slic``, ``alignment``,
            ``similarity``, ``threshold``, ``paint``).
    """

    mask: np.ndarray
    similarity: np.ndarray
    labels: np.ndarray
    features: np.ndarray
    threshold: float
    contrast: bool = True
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    cosine: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float64))
    times: Dict[str, float] = field(default_factory=dict)


def _as_features(f: Any, name: str) -> np.ndarray:
    a = np.asarray(f)
    if a.ndim != 3 or not np.issubdtype(a.dtype, np.floating) or 0 in a.shape:
        raise ValueError(
            f"{name}: the backbone must return a float array of shape (h, w, D), got "
            f"{a.dtype} array of shape {a.shape}"
        )
    return np.ascontiguousarray(a, dtype=np.float32)


class PrototypeSegmenter(Locked):
    """TARTS segmentation from a reference (§3.3–3.4), with the EMA update of §3.5.2.

    Args:
        backbone: callable ``image (H×W×3 uint8) -> (h×w×D float32)``, e.g.
            :class:`travrs.OnnxBackbone` or :class:`travrs.HandcraftedBackbone`.
        reference: a reference image (``H×W×3`` uint8) of the traversable
            terrain, a list of them (all their patches are pooled), or a
            precomputed prototype: a float vector ``(D,)`` or ``(k, D)``.
        n_segments, compactness: SLIC parameters (paper: K = 400, 30); a
            frame with fewer pixels than ``n_segments`` gets one seed per pixel.
        threshold: ``"valley"`` (default, the paper's valley-emphasis Otsu),
            ``"otsu"``, ``"mean"``, ``"median"``, or ``"valley-code"``.
        alignment: ``"coverage"`` (default, the paper's rule with ``eta``),
            ``"code"`` (the authors' code rule) or ``"bilinear"``.
        eta: the coverage fraction above which a patch counts as covered
            (paper: 0.85).
        weighting: ``"superpixel"`` (default: each superpixel counts once in
            the threshold's histogram, the paper's ``{c_k}``) or ``"pixel"``.
        n_prototypes: beyond the paper, keep up to this many prototypes
            (spherical k-means of the reference patches, deterministic
            seeding) and score each superpixel by its best match; 1 is the
            paper's single mean prototype. Ignored for a precomputed prototype.
        superpixels: optional callable ``image -> H×W int labels`` replacing
            the built-in SLIC (``travrs.slic``, run in the same Rust call as
            the matching), e.g. ``fast_slic``; the matching is then a
            separate Rust call.

    Threads: a segmenter may be shared. ``segment`` keeps no state and runs
    in parallel from several threads (the backbone and ``superpixels`` are
    called from each: ``HandcraftedBackbone`` and ``OnnxBackbone`` allow
    it). ``update`` is atomic: concurrent updates are applied one after the
    other, none lost, and a frame is segmented with the prototype before or
    after an update, never a mixture.

    Raises:
        ValueError / TypeError: bad options, a reference image smaller than
            one patch, a zero or non-finite prototype.
    """

    def __init__(
        self,
        backbone: Backbone,
        reference: Any,
        n_segments: int = 400,
        compactness: float = 30.0,
        threshold: str = "valley",
        alignment: str = "coverage",
        eta: float = 0.85,
        weighting: str = "superpixel",
        n_prototypes: int = 1,
        superpixels: Optional[Callable[[np.ndarray], np.ndarray]] = None,
    ) -> None:
        if not callable(backbone):
            raise TypeError(f"backbone: expected a callable image -> features, got {type(backbone).__name__}")
        self.backbone = backbone
        self.threshold = _args.choice("threshold", threshold, THRESHOLDS)
        self.alignment = _args.choice("alignment", alignment, ALIGNMENTS)
        self.weighting = _args.choice("weighting", weighting, WEIGHTINGS)
        self.eta = _args.real("eta", eta, lo=0.0, hi=1.0, hi_open=True)
        self.n_segments = _args.integer("n_segments", n_segments, 1, 2**31 - 1)
        self.compactness = _args.positive("compactness", compactness)
        self.n_prototypes = _args.integer("n_prototypes", n_prototypes, 1, 2**31 - 1)
        self.superpixels = superpixels
        self._init_lock()  # serialises update(); segment() reads self._prototypes once
        self._prototypes = self._make_prototypes(reference)

    # -- the prototype -----------------------------------------------------

    def _make_prototypes(self, reference: Any) -> np.ndarray:
        if isinstance(reference, (list, tuple)):
            images = list(reference)
            if not images:
                raise ValueError("reference: expected at least one reference image, got an empty list")
        elif isinstance(reference, np.ndarray) and reference.dtype == np.uint8:
            images = [reference]
        else:
            p = np.asarray(reference)
            if not np.issubdtype(p.dtype, np.floating) or p.ndim not in (1, 2) or p.size == 0:
                raise TypeError(
                    "reference: expected a uint8 image (H, W, 3), a list of them, or a float prototype (D,) "
                    f"or (k, D), got {p.dtype} array of shape {p.shape}"
                )
            p = np.ascontiguousarray(np.atleast_2d(p), dtype=np.float32)
            _check_prototypes(p)
            return p
        grids = []
        for i, im in enumerate(images):
            img = check_image(im, f"reference[{i}]" if len(images) > 1 else "reference")
            grids.append(_as_features(self.backbone(img), "reference"))
        return _core.reference_prototypes(grids, self.n_prototypes)

    @property
    def prototype(self) -> np.ndarray:
        """The prototype, float32 ``(D,)``, or ``(k, D)`` when several are kept
        (a copy: change it through :meth:`update`)."""
        p = self._prototypes.copy()
        return p[0] if p.shape[0] == 1 else p

    @property
    def dim(self) -> int:
        """The feature dimension ``D``."""
        return int(self._prototypes.shape[1])

    def update(self, feature: Any, momentum: float = 0.9) -> float:
        """EMA step of TARTS §3.5.2: ``p <- momentum·p + (1 − momentum)·feature``.

        With several prototypes, the one most similar (cosine) to ``feature``
        is updated.

        Args:
            feature: ``(D,)`` float, e.g. the masked mean ``f_new`` of a
                footprint's patches.
            momentum: ``α`` in ``[0, 1]`` (paper: 0.9).

        Returns:
            The L2 norm of the prototype's change.

        Raises:
            TypeError: ``momentum`` not a real number.
            ValueError: wrong shape, NaN or infinite values, ``momentum``
                outside ``[0, 1]``, or an update that would leave a zero
                prototype or one beyond float32's range (the prototype is
                then unchanged).
        """
        f = np.asarray(feature, dtype=np.float64)
        if f.shape != (self.dim,):
            raise ValueError(f"feature: expected shape ({self.dim},), got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError("feature: holds NaN or infinite values")
        m = _args.real("momentum", momentum, 0.0, hi=1.0)
        with self._lock:  # read, change and store as one step: a concurrent update is not lost
            return self._update(f, m)

    def _update(self, f: np.ndarray, m: float) -> float:
        """The step of :meth:`update` on checked arguments, the lock held."""
        P = self._prototypes.astype(np.float64)
        j = 0
        if P.shape[0] > 1:
            fn = np.linalg.norm(f)
            cos = P @ f / (np.linalg.norm(P, axis=1) * (fn if fn > 0 else 1.0))
            j = int(np.argmax(cos))
        new = m * P[j] + (1.0 - m) * f
        with np.errstate(over="ignore"):
            stored = new.astype(np.float32)
        if not np.all(np.isfinite(stored)):  # and then the norms below would overflow too
            raise ValueError("feature: this update would take the prototype beyond float32's range")
        # a (numerically) zero prototype has no direction: cosine is undefined
        if np.linalg.norm(new) <= 1e-6 * max(np.linalg.norm(P[j]), np.linalg.norm(f)):
            raise ValueError("feature: this update would make the prototype (numerically) the zero vector")
        change = float(np.linalg.norm(new - P[j]))
        # Changed in a copy, then stored whole: a segment() running meanwhile
        # reads the old prototype or the new one, never one being written.
        prototypes = self._prototypes.copy()
        prototypes[j] = stored
        self._prototypes = prototypes
        return change

    # -- segmentation ------------------------------------------------------

    def _labels(self, image: np.ndarray) -> np.ndarray:
        assert self.superpixels is not None
        lab = np.asarray(self.superpixels(image))
        if lab.shape != image.shape[:2] or not np.issubdtype(lab.dtype, np.integer):
            raise ValueError(
                f"superpixels: expected an integer label map of shape {image.shape[:2]}, got "
                f"{lab.dtype} array of shape {lab.shape}"
            )
        if lab.size and (lab.min() < np.iinfo(np.int32).min or lab.max() > np.iinfo(np.int32).max):
            # astype(int32) would wrap them: 2**32 became 0, merging two regions.
            raise ValueError(f"superpixels: expected labels that fit int32, got values in [{lab.min()}, {lab.max()}]")
        return np.ascontiguousarray(lab, dtype=np.int32)

    def segment(self, image: np.ndarray) -> PrototypeResult:
        """Segments one frame (TARTS §3.4): SLIC, alignment, cosine to the
        prototype, min–max normalisation, threshold.

        The backbone's grid must *match* the image: ``1 ≤ h ≤ H`` and
        ``1 ≤ w ≤ W`` (at least one pixel per patch; any such grid is laid
        over the whole image with real-valued cell boundaries) and ``D`` equal
        to the prototype's.

        Raises:
            TypeError / ValueError: not an ``H×W×3`` uint8 image, a grid that
                does not match it, features holding NaN or infinite values
                (a broken model: no defined similarity exists).
            MemoryError: an image too large for the memory available; the
                message names the buffer and its size.
        """
        img = check_image(image)
        feats = _as_features(self.backbone(img), "features")
        if feats.shape[2] != self.dim:
            raise ValueError(
                f"features: the backbone returned D = {feats.shape[2]}, but the prototype has D = {self.dim}"
            )
        if self.superpixels is None:  # SLIC and matching in one Rust call
            # A frame with fewer pixels than n_segments gets one seed per pixel.
            k = min(self.n_segments, img.shape[0] * img.shape[1])
            r = _core.segment_frame(
                img, feats, self._prototypes, k, self.compactness,
                self.alignment, self.eta, self.threshold, self.weighting,
            )
            labels = r["labels"]
        else:
            labels = self._labels(img)
            r = _core.match_superpixels(
                labels, feats, self._prototypes, self.alignment, self.eta, self.threshold, self.weighting
            )
        return PrototypeResult(
            mask=r["mask"],
            similarity=r["similarity"],
            labels=labels,
            features=feats,
            threshold=float(r["threshold"]),
            contrast=bool(r["contrast"]),
            scores=r["scores"],
            cosine=r["cosine"],
            times=dict(r["times"]),
        )

    def __repr__(self) -> str:
        return (
            f"PrototypeSegmenter({self.backbone!r}, prototypes={self._prototypes.shape[0]}x{self.dim}, "
            f"threshold={self.threshold!r}, alignment={self.alignment!r})"
        )


def _check_prototypes(p: np.ndarray) -> None:
    if not np.all(np.isfinite(p)):
        raise ValueError("reference: the prototype holds NaN or infinite values")
    if np.any(~p.any(axis=1)):
        raise ValueError("reference: a prototype is the zero vector; cosine similarity is undefined")
