"""Evaluation measures: traversability scores and superpixel quality.

Traversability (binary, the traversable class is "positive"):
precision, recall, F-score, IoU and pixel accuracy, per image and summarised
over images as mean and standard deviation, as in both papers.

Superpixels: boundary recall within a tolerance, undersegmentation error
(Neubert & Protzel's corrected form) and the adjusted Rand index.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterable, Optional, Sequence

import numpy as np

__all__ = [
    "Scores",
    "binary_scores",
    "summarize",
    "boundary_map",
    "boundary_recall",
    "undersegmentation_error",
    "adjusted_rand_index",
    "connected_segments",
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
        return self.tp + self.fp + self.fn + self.tn

    @property
    def precision(self) -> float:
        d = self.tp + self.fp
        return self.tp / d if d else (1.0 if self.fn == 0 else 0.0)

    @property
    def recall(self) -> float:
        d = self.tp + self.fn
        return self.tp / d if d else (1.0 if self.fp == 0 else 0.0)

    @property
    def f_score(self) -> float:
        p, r = self.precision, self.recall
        return 2 * p * r / (p + r) if p + r > 0 else 0.0

    @property
    def iou(self) -> float:
        d = self.tp + self.fp + self.fn
        return self.tp / d if d else 1.0

    @property
    def accuracy(self) -> float:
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
    """
    pred = np.asarray(pred, dtype=bool)
    positive = np.asarray(positive, dtype=bool)
    if pred.shape != positive.shape:
        raise ValueError(f"pred: expected shape {positive.shape} (the ground truth's), got {pred.shape}")
    if valid is None:
        valid = np.ones(pred.shape, dtype=bool)
    else:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != pred.shape:
            raise ValueError(f"valid: expected shape {pred.shape}, got {valid.shape}")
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
    scores = list(scores)
    if not scores:
        raise ValueError("scores: expected at least one image, got none")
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
    lab = np.asarray(labels)
    b = np.zeros(lab.shape, dtype=bool)
    b[:, :-1] |= lab[:, :-1] != lab[:, 1:]
    b[:-1, :] |= lab[:-1, :] != lab[1:, :]
    return b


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
    """
    lab = np.asarray(labels)
    gt = np.asarray(ground_truth)
    if lab.shape != gt.shape:
        raise ValueError(f"labels: expected shape {gt.shape} (the ground truth's), got {lab.shape}")
    if tolerance < 0:
        raise ValueError(f"tolerance: expected an integer >= 0, got {tolerance}")
    gb = boundary_map(gt)
    n = int(gb.sum())
    if n == 0:
        return 1.0
    sb = _dilate(boundary_map(lab), int(tolerance))
    return float(np.count_nonzero(gb & sb)) / n


def _contingency(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = np.asarray(a).ravel()
    b = np.asarray(b).ravel()
    if a.shape != b.shape:
        raise ValueError(f"label maps differ in size: {a.size} and {b.size}")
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
    gt = np.asarray(ground_truth)
    if lab.shape != gt.shape:
        raise ValueError(f"labels: expected shape {gt.shape} (the ground truth's), got {lab.shape}")
    c = _contingency(lab, gt)  # superpixels × segments
    size = c.sum(axis=1, keepdims=True)
    err = np.minimum(c, size - c)
    return float(err[c > 0].sum()) / lab.size


def adjusted_rand_index(a: np.ndarray, b: np.ndarray) -> float:
    """Adjusted Rand index (Hubert & Arabie, 1985) of two label maps of the
    same shape; 1 for identical partitions, about 0 for independent ones."""
    c = _contingency(a, b).astype(np.float64)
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
    in which each connected region of one class is one segment."""
    import cv2

    cls = np.asarray(classes)
    if cls.ndim != 2:
        raise ValueError(f"classes: expected a 2-D class map, got shape {cls.shape}")
    out = np.full(cls.shape, -1, dtype=np.int32)
    nxt = 0
    for v in np.unique(cls):
        n, comp = cv2.connectedComponents((cls == v).astype(np.uint8), connectivity=connectivity)
        sel = comp > 0
        out[sel] = comp[sel] - 1 + nxt
        nxt += n - 1
    return out
