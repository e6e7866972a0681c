"""Evaluation measures: traversability scores and superpixel quality.

Traversability (binary, the traversable class is "positive"):
precision, recall, F-score, IoU and pixel accuracy, per image and summarised
over images as mean and standard deviation, as in both papers.

Superpixels: boundary recall within a tolerance, undersegmentation error
(Neubert & Protzel's corrected form) and the adjusted Rand index.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Sequence, Tuple

import numpy as np

from ._args import integer

__all__ = [
    "Scores",
    "binary_scores",
    "summarize",
    "boundary_map",
    "boundary_recall",
    "undersegmentation_error",
    "adjusted_rand_index",
    "connected_segments",
    "RocCurve",
    "roc_curve",
]


@dataclass(frozen=True)
class Scores:
    """Confusion counts of one image (or of several pooled) and the measures.

    Degenerate denominators have defined values, never NaN: with nothing
    predicted positive, precision is 1 when there was nothing to find and 0
    otherwise; recall likewise with nothing to find; IoU of two empty sets
    is 1; F-score is 0 when precision and recall are both 0.
    """

    tp: int
    fp: int
    fn: int
    tn: int

    @property
    def total(self) -> int:
        """All pixels counted, TP + FP + FN + TN."""
        return self.tp + self.fp + self.fn + self.tn

    @property
    def precision(self) -> float:
        """TP / (TP + FP); with nothing predicted, 1 if nothing was to be found, else 0."""
        d = self.tp + self.fp
        return self.tp / d if d else (1.0 if self.fn == 0 else 0.0)

    @property
    def recall(self) -> float:
        """TP / (TP + FN); with nothing to find, 1 if nothing was predicted, else 0."""
        d = self.tp + self.fn
        return self.tp / d if d else (1.0 if self.fp == 0 else 0.0)

    @property
    def f_score(self) -> float:
        """2PR / (P + R), the harmonic mean of precision and recall (0 when both are 0)."""
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r > 0 else 0.0

    @property
    def iou(self) -> float:
        """TP / (TP + FP + FN), intersection over union of the traversable class (1 when both are empty)."""
        d = self.tp + self.fp + self.fn
        return self.tp / d if d else 1.0

    @property
    def accuracy(self) -> float:
        """(TP + TN) / total, the pixel accuracy (1 for no pixel)."""
        return (self.tp + self.tn) / self.total if self.total else 1.0

    def __add__(self, other: "Scores") -> "Scores":
        return Scores(self.tp + other.tp, self.fp + other.fp, self.fn + other.fn, self.tn + other.tn)

    def as_dict(self) -> Dict[str, float]:
        """The five measures (fractions in [0, 1]) and the four counts."""
        return {
            "precision": self.precision,
            "recall": self.recall,
            "f_score": self.f_score,
            "iou": self.iou,
            "accuracy": self.accuracy,
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.fn,
            "tn": self.tn,
        }


MEASURES = ("precision", "recall", "f_score", "iou", "accuracy")


def binary_scores(pred: np.ndarray, positive: np.ndarray, valid: Optional[np.ndarray] = None) -> Scores:
    """Confusion counts of a predicted mask against the ground truth.

    Args:
        pred: predicted traversable mask (bool, ``H×W``).
        positive: ground-truth traversable mask (bool, ``H×W``).
        valid: pixels that count (bool, ``H×W``); ``None`` counts every pixel.

    A mask may also be an integer array of 0 and one other value (0/1,
    0/255: non-zero is True); a score map (floats) or several non-zero
    values raise ``TypeError``: threshold it first.
    """
    pred = _mask(pred, "pred")
    positive = _mask(positive, "positive")
    if pred.shape != positive.shape:
        raise ValueError(f"pred: expected shape {positive.shape} (the ground truth's), got {pred.shape}")
    valid = _valid_mask(valid, pred.shape, "valid")
    tp = int(np.count_nonzero(pred & positive & valid))
    fp = int(np.count_nonzero(pred & ~positive & valid))
    fn = int(np.count_nonzero(~pred & positive & valid))
    tn = int(np.count_nonzero(~pred & ~positive & valid))
    return Scores(tp, fp, fn, tn)


def summarize(scores: Sequence[Scores]) -> Dict[str, Dict[str, float]]:
    """Mean and (population) standard deviation of each measure over images,
    and the measure of all pixels pooled.

    Returns ``{measure: {"mean": .., "std": .., "pooled": ..}}`` for
    precision, recall, f_score, iou and accuracy, plus ``{"images": {"n": N}}``.
    """
    try:
        scores = list(scores)
    except TypeError:
        raise TypeError(f"scores: expected a sequence of Scores, got {scores!r}") from None
    if not scores:
        raise ValueError("scores: expected at least one image, got none")
    for i, s in enumerate(scores):
        if not isinstance(s, Scores):
            raise TypeError(f"scores[{i}]: expected a Scores (from binary_scores), got {s!r}")
    pooled = scores[0]
    for s in scores[1:]:
        pooled = pooled + s
    out: Dict[str, Dict[str, float]] = {}
    for m in MEASURES:
        v = np.array([getattr(s, m) for s in scores], dtype=float)
        out[m] = {"mean": float(v.mean()), "std": float(v.std()), "pooled": float(getattr(pooled, m))}
    out["images"] = {"n": float(len(scores))}
    return out


# ---------------------------------------------------------------- superpixels


def boundary_map(labels: np.ndarray) -> np.ndarray:
    """Pixels whose right or lower neighbour has another label (bool ``H×W``)."""
    lab = _label_map(labels, "labels")
    b = np.zeros(lab.shape, dtype=bool)
    b[:, :-1] |= lab[:, :-1] != lab[:, 1:]
    b[:-1, :] |= lab[:-1, :] != lab[1:, :]
    return b


def _label_map(labels: np.ndarray, name: str) -> np.ndarray:
    """``labels`` as a 2-D array, or ``ValueError`` naming it."""
    lab = _labels(labels, name)
    if lab.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D label map, got shape {lab.shape}")
    return lab


def _labels(labels: np.ndarray, name: str) -> np.ndarray:
    """``labels`` as an array, or ``ValueError`` naming it when it holds NaN:
    NaN differs from itself, so it would be a boundary everywhere and a
    region of its own per pixel, or one region, depending on the function
    and the NumPy version."""
    lab = np.asarray(labels)
    if lab.dtype.kind in "fc" and np.isnan(lab).any():
        raise ValueError(f"{name}: holds NaN values")
    return lab


def _mask(m: np.ndarray, name: str) -> np.ndarray:
    """``m`` as a bool array: bool values, or a mask image's integers, 0 and
    one other value (0/1, 0/255: non-zero is True). Anything else (a float
    score map, NaN, several non-zero values) raises ``TypeError``."""
    a = np.asarray(m)
    if a.dtype == bool:
        return a
    if a.dtype.kind in "iu" and np.unique(a[a != 0]).size <= 1:
        return a != 0
    if a.size == 0 and a.dtype.kind == "f":  # np.asarray([]) is float64
        return a.astype(bool)
    kind = f"{a.dtype} values" if a.dtype.kind not in "iu" else "integers with several non-zero values"
    raise TypeError(f"{name}: expected a bool mask (or a 0/1, 0/255 mask image), got {kind} "
                    f"(threshold a score map first, e.g. scores > t)")


def _valid_mask(valid: Optional[np.ndarray], shape: Tuple[int, ...], name: str) -> np.ndarray:
    """``valid`` as a bool mask of ``shape`` (all True for None)."""
    if valid is None:
        return np.ones(shape, dtype=bool)
    v = _mask(valid, name)
    if v.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {v.shape}")
    return v


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    if radius <= 0:
        return mask.copy()
    import cv2

    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    return cv2.dilate(mask.astype(np.uint8), k).astype(bool)


def boundary_recall(labels: np.ndarray, ground_truth: np.ndarray, tolerance: int = 2) -> float:
    """Share of ground-truth boundary pixels with a superpixel boundary pixel
    within ``tolerance`` pixels (a ``(2t+1)²`` square window).

    Both boundary maps mark a pixel whose right or lower neighbour differs
    (:func:`boundary_map`). Returns 1.0 when the ground truth has no boundary.
    ``tolerance`` is an integer >= 0; one at least the image's larger side
    reaches every pixel (and is computed as that).
    """
    lab = _label_map(labels, "labels")
    gt = _label_map(ground_truth, "ground_truth")
    if lab.shape != gt.shape:
        raise ValueError(f"labels: expected shape {gt.shape} (the ground truth's), got {lab.shape}")
    tolerance = integer("tolerance", tolerance, lo=0)
    gb = boundary_map(gt)
    n = int(gb.sum())
    if n == 0:
        return 1.0
    sb = _dilate(boundary_map(lab), min(tolerance, max(lab.shape)))
    return float(np.count_nonzero(gb & sb)) / n


def _contingency(a: np.ndarray, b: np.ndarray, names: Tuple[str, str]) -> np.ndarray:
    """Contingency table of two label maps of one (non-empty) shape;
    ``names`` are the arguments' names, for the errors."""
    a = _labels(a, names[0])
    b = _labels(b, names[1])
    if a.shape != b.shape:
        raise ValueError(f"{names[0]}: expected shape {b.shape} (the same as {names[1]}'s), got {a.shape}")
    if a.size == 0:
        raise ValueError(f"{names[0]}, {names[1]}: expected non-empty label maps, got shape {a.shape}")
    a, b = a.ravel(), b.ravel()
    _, ai = np.unique(a, return_inverse=True)
    _, bi = np.unique(b, return_inverse=True)
    na, nb = int(ai.max()) + 1, int(bi.max()) + 1
    return np.bincount(ai.astype(np.int64) * nb + bi, minlength=na * nb).reshape(na, nb)


def undersegmentation_error(labels: np.ndarray, ground_truth: np.ndarray) -> float:
    """Undersegmentation error (Neubert & Protzel, 2012):
    ``UE = (1/N) Σ_g Σ_{s∩g≠∅} min(|s∩g|, |s∖g|)``, over ground-truth
    segments ``g`` and superpixels ``s``; 0 is perfect.
    """
    lab = np.asarray(labels)
    c = _contingency(lab, ground_truth, ("labels", "ground_truth"))  # superpixels × segments
    size = c.sum(axis=1, keepdims=True)
    err = np.minimum(c, size - c)
    return float(err[c > 0].sum()) / lab.size


def adjusted_rand_index(a: np.ndarray, b: np.ndarray) -> float:
    """Adjusted Rand index (Hubert & Arabie, 1985) of two label maps of the
    same shape; 1 for identical partitions, about 0 for independent ones."""
    c = _contingency(a, b, ("a", "b")).astype(np.float64)
    n = c.sum()

    def comb2(x: np.ndarray) -> float:
        return float((x * (x - 1) / 2).sum())

    sum_ij = comb2(c)
    sum_a = comb2(c.sum(axis=1))
    sum_b = comb2(c.sum(axis=0))
    total = n * (n - 1) / 2
    expected = sum_a * sum_b / total if total else 0.0
    max_index = (sum_a + sum_b) / 2
    if max_index == expected:
        return 1.0
    return (sum_ij - expected) / (max_index - expected)


def connected_segments(classes: np.ndarray, connectivity: int = 4) -> np.ndarray:
    """Splits a class map into connected regions: a label map (int32, from 0)
    in which each connected region of one class is one segment.
    ``connectivity`` is 4 or 8; NaN classes raise ``ValueError``."""
    import cv2

    cls = np.asarray(classes)
    if cls.ndim != 2:
        raise ValueError(f"classes: expected a 2-D class map, got shape {cls.shape}")
    if integer("connectivity", connectivity) not in (4, 8):
        raise ValueError(f"connectivity: expected 4 or 8, got {connectivity!r}")
    if cls.dtype.kind in "fc" and np.isnan(cls).any():
        raise ValueError("classes: holds NaN values")
    out = np.full(cls.shape, -1, dtype=np.int32)
    nxt = 0
    for v in np.unique(cls):
        # Wu's algorithm (SAUF), named: OpenCV 4.5.5's default for 4-connectivity
        # (Spaghetti) crashes on some masks.
        n, comp = cv2.connectedComponentsWithAlgorithm(
            (cls == v).astype(np.uint8), connectivity, cv2.CV_32S, cv2.CCL_WU)
        sel = comp > 0
        out[sel] = comp[sel] - 1 + nxt
        nxt += n - 1
    return out


# ---------------------------------------------------------------- ROC


@dataclass(frozen=True)
class RocCurve:
    """A receiver operating characteristic: the decision ``score >= t`` swept
    over every distinct score ``t`` (highest first).

    Attributes:
        thresholds: the distinct scores, decreasing (float64, or the
            scores' integer type when every map holds integers, so that
            integers beyond 2**53 stay exact); point ``i`` predicts
            positive where ``score >= thresholds[i]``.
        tpr, fpr: true- and false-positive rates at each threshold, with the
            point (0, 0) (nothing predicted) prepended, so both have
            ``len(thresholds) + 1`` values.
        auc: area under the curve (trapezoidal rule), in [0, 1].
        positives, negatives: pixel counts of the two classes.
    """

    thresholds: np.ndarray
    tpr: np.ndarray
    fpr: np.ndarray
    auc: float
    positives: int
    negatives: int

    def at(self, threshold: float) -> "tuple[float, float]":
        """``(fpr, tpr)`` of the decision ``score >= threshold`` (any real
        number or ±infinity; not NaN)."""
        if isinstance(threshold, (bool, np.bool_)) or not isinstance(threshold, numbers.Real):
            raise TypeError(f"threshold: expected a number, got {threshold!r}")
        if math.isnan(threshold):
            raise ValueError("threshold: expected a number, got NaN")
        # k: how many thresholds are >= threshold (they decrease)
        t = self.thresholds
        k = len(t) - int(np.searchsorted(t[::-1], threshold, side="left"))
        return float(self.fpr[k]), float(self.tpr[k])


def _one_integer_type(maps: list) -> list:
    """Integer score maps in one integer type, so that they concatenate
    exactly: NumPy would make int64 and uint64 maps float64, whose 53-bit
    mantissa merges distinct scores into ties. int64 when every value fits
    it, else uint64 when none is negative; other dtype mixes are returned
    as they are.

    Raises:
        ValueError: int64 and uint64 maps whose values fit neither type."""
    if not maps or any(m.dtype.kind not in "iu" for m in maps) or np.result_type(*maps).kind in "iu":
        return maps
    top = max((int(m.max()) for m in maps if m.size), default=0)
    bottom = min((int(m.min()) for m in maps if m.size), default=0)
    for t in (np.int64, np.uint64):
        if np.iinfo(t).min <= bottom and top <= np.iinfo(t).max:
            return [m.astype(t) for m in maps]
    raise ValueError(f"scores: integer maps from {bottom} to {top} fit no one integer type; convert them to floats")


def roc_curve(
    scores: "np.ndarray | Sequence[np.ndarray]",
    positive: "np.ndarray | Sequence[np.ndarray]",
    valid: "Optional[np.ndarray | Sequence[np.ndarray]]" = None,
) -> RocCurve:
    """ROC of score maps against ground truth, pooled over all valid pixels.

    This is the threshold sweep of the papers' ROC figures (the generative
    model's Fig. 6 sweeps the log posterior ratio; for TARTS the swept
    score is the normalised similarity, whose operating point is ``τ``).

    Args:
        scores: one ``H×W`` score map or a list of them (any real values;
            higher means "more traversable"); integer scores are compared
            exactly.
        positive: the ground-truth traversable masks, same shapes.
        valid: the pixels that count (None: all).

    Raises:
        ValueError: shapes that differ, NaN scores, or no positive or no
            negative pixel (a rate would be undefined).
        TypeError: scores that are not real numbers, masks that are not
            bool (or a 0/1 or 0/255 mask image).
    """
    def as_list(x: "np.ndarray | Sequence[np.ndarray]") -> list:
        return [x] if isinstance(x, np.ndarray) else list(x)

    s_list, p_list = as_list(scores), as_list(positive)
    v_list = [None] * len(s_list) if valid is None else as_list(valid)
    if not (len(s_list) == len(p_list) == len(v_list)) or not s_list:
        raise ValueError(
            f"scores: expected as many score maps as masks (at least one), got {len(s_list)}, {len(p_list)}, {len(v_list)}"
        )
    ss, ps = [], []
    for i, (s, p, v) in enumerate(zip(s_list, p_list, v_list)):
        s = np.asarray(s)
        if s.dtype.kind not in "iu":
            if s.dtype.kind not in "fb":
                raise TypeError(f"scores[{i}]: expected real numbers, got {s.dtype} values")
            s = s.astype(np.float64)
        p = _mask(p, f"positive[{i}]")
        if s.shape != p.shape:
            raise ValueError(f"scores[{i}]: expected shape {p.shape} (the ground truth's), got {s.shape}")
        v = _valid_mask(v, p.shape, f"valid[{i}]")
        if np.isnan(s[v]).any():
            raise ValueError(f"scores[{i}]: holds NaN values")
        ss.append(s[v])
        ps.append(p[v])
    s = np.concatenate(_one_integer_type(ss))
    p = np.concatenate(ps)
    n_pos = int(p.sum())
    n_neg = int(p.size - n_pos)
    if n_pos == 0 or n_neg == 0:
        raise ValueError(
            f"positive: a ROC needs both classes among the valid pixels, got {n_pos} positive and {n_neg} negative"
        )
    order = np.argsort(s, kind="stable")[::-1]  # not -s: unsigned integers
    s, p = s[order], p[order]
    tp = np.cumsum(p, dtype=np.int64)
    fp = np.cumsum(~p, dtype=np.int64)
    last = np.flatnonzero(np.r_[s[1:] != s[:-1], True])  # last index of each distinct score
    tpr = np.r_[0.0, tp[last] / n_pos]
    fpr = np.r_[0.0, fp[last] / n_neg]
    auc = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2.0))
    return RocCurve(s[last].copy(), tpr, fpr, auc, n_pos, n_neg)
