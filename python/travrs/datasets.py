"""Labelled image folders and the evaluation protocols that read them.

A labelled folder holds image files ``NAME.ext`` beside label files
``NAME_gt.png`` or ``NAME_labels.png``. A protocol turns a label image into
the ground truth: which pixels are traversable ("positive") and which count
at all ("valid"). The protocols are those of the evaluation data's README:

* ``static``: ``_gt.png`` masks, 255 (any value > 127) traversable, every
  pixel counts (the generative-model paper's Static Traversability set);
* ``ycor-trail``: Yamaha-CMU Off-Road palette indices, positive 1 and 3
  (smooth and rough trail), ignored 0 (void, the hood) and 2 (grass);
* ``camvid-road``: CamVid class ids, positive 3 (road), ignored 11;
* ``binary``: any mask, non-zero traversable; ``ignore`` values optional.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from ._args import int_tuple, integer, names
from .io import IMAGE_SUFFIXES, read_image, read_label_image

__all__ = ["Protocol", "PROTOCOLS", "ground_truth", "LabelledImage", "find_pairs", "load_labelled", "resize_labels"]


@dataclass(frozen=True)
class Protocol:
    """Which label values are traversable and which are left out."""

    name: str
    positive: Optional[Tuple[int, ...]]  # None: any value above `threshold`
    ignore: Tuple[int, ...] = ()
    threshold: int = 0
    label_suffixes: Tuple[str, ...] = ("_gt", "_labels")


PROTOCOLS: Dict[str, Protocol] = {
    "static": Protocol("static", None, (), threshold=127),
    "ycor-trail": Protocol("ycor-trail", (1, 3), (0, 2)),
    "camvid-road": Protocol("camvid-road", (3,), (11,)),
    "binary": Protocol("binary", None, (), threshold=0),
}


def _ignore_values(ignore: Optional[Sequence[int]]) -> Tuple[int, ...]:
    """``ignore`` as a tuple of ints: None, or any sequence or array of
    integers (not a string, a lone number or floats)."""
    if ignore is None:
        return ()
    if isinstance(ignore, np.ndarray):
        ignore = ignore.tolist()  # a 0-d array becomes a lone number, floats stay floats
    if isinstance(ignore, (str, bytes)) or not hasattr(ignore, "__iter__"):
        raise TypeError(f"ignore: expected a list of integer label values, got {ignore!r}")
    return tuple(integer(f"ignore[{i}]", v) for i, v in enumerate(ignore))


def get_protocol(protocol: "str | Protocol", ignore: Optional[Sequence[int]] = ()) -> Protocol:
    """Looks a protocol up by name; ``ignore`` adds label values to leave out
    (a list, tuple or array of integers; None or empty adds none)."""
    extra = _ignore_values(ignore)
    if isinstance(protocol, Protocol):
        p = protocol
    elif not isinstance(protocol, str):
        raise TypeError(f"protocol: expected a protocol name or a Protocol, got {protocol!r}")
    else:
        try:
            p = PROTOCOLS[protocol]
        except KeyError:
            raise ValueError(
                f"protocol: expected one of {', '.join(sorted(PROTOCOLS))}, got {protocol!r}"
            ) from None
    if extra:
        p = Protocol(p.name, p.positive, tuple(p.ignore) + extra, p.threshold, p.label_suffixes)
    return p


def ground_truth(labels: np.ndarray, protocol: "str | Protocol", ignore: Optional[Sequence[int]] = ()) -> Tuple[np.ndarray, np.ndarray]:
    """``(positive, valid)`` boolean masks of a label image under a protocol."""
    p = get_protocol(protocol, ignore)
    lab = np.asarray(labels)
    if lab.ndim == 3:
        lab = lab[..., 0]
    if p.positive is None:
        positive = lab > p.threshold
    else:
        positive = np.isin(lab, p.positive)
    valid = ~np.isin(lab, p.ignore) if p.ignore else np.ones(lab.shape, dtype=bool)
    return positive & valid, valid


@dataclass
class LabelledImage:
    """One image of a labelled folder with its ground truth."""

    name: str
    image: np.ndarray  # H×W×3 uint8 RGB
    labels: np.ndarray  # H×W raw label values
    positive: np.ndarray  # H×W bool
    valid: np.ndarray  # H×W bool
    image_path: Path = field(default=Path())
    label_path: Path = field(default=Path())


def find_pairs(folder: "str | Path", suffixes: Sequence[str] = ("_gt", "_labels")) -> List[Tuple[Path, Path]]:
    """``(image, label)`` file pairs of a folder, sorted by image name.

    A label file is ``NAME<suffix>.png`` for an image ``NAME.<ext>``;
    ``suffixes`` is a list or tuple of non-empty strings.
    """
    suffixes = names("suffixes", suffixes)
    if "" in suffixes:
        raise ValueError(f"suffixes: expected non-empty suffixes, got {suffixes!r}")
    d = Path(folder)
    if not d.is_dir():
        raise NotADirectoryError(f"not a folder: {d}")
    files = {p.name: p for p in d.iterdir() if p.is_file()}
    pairs = []
    for p in sorted(files.values()):
        if p.suffix.lower() not in IMAGE_SUFFIXES or any(p.stem.endswith(s) for s in suffixes):
            continue
        for s in suffixes:
            lab = d / f"{p.stem}{s}.png"
            if lab.name in files:
                pairs.append((p, lab))
                break
    return pairs


def _size(size: Tuple[int, int]) -> Tuple[int, int]:
    """``size`` as ``(width, height)``, two positive integers."""
    w, h = int_tuple("size", size, 2)
    if min(w, h) < 1:
        raise ValueError(f"size: expected a (width, height) of positive integers, got {(w, h)!r}")
    return w, h


def resize_labels(labels: np.ndarray, size: Tuple[int, int]) -> np.ndarray:
    """``labels`` resized to ``size = (width, height)`` by the nearest source
    pixel to each output pixel's centre: output ``(x, y)`` takes source
    ``(⌊(x + ½)·W/w⌋, ⌊(y + ½)·H/h⌋)``. This keeps the labels on the image
    that area interpolation gives; ``cv2.INTER_NEAREST`` takes
    ``⌊x·W/w⌋``, the top-left of each cell, which shifted the labels by
    about half an output pixel (2% of YCOR's pixels at 160×120).

    Raises:
        TypeError, ValueError: ``size`` not two positive integers, or
            ``labels`` not a non-empty 2-D integer map."""
    w, h = _size(size)
    lab = np.asarray(labels)
    if lab.ndim != 2 or lab.size == 0 or lab.dtype.kind not in "iub":
        raise ValueError(f"labels: expected a non-empty 2-D integer label map, got {lab.dtype} of shape {lab.shape}")
    H, W = lab.shape
    rows = np.minimum(((np.arange(h) + 0.5) * H / h).astype(np.int64), H - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * W / w).astype(np.int64), W - 1)
    return lab[np.ix_(rows, cols)].astype(np.int32)


def load_labelled(folder: "str | Path", protocol: "str | Protocol", size: Optional[Tuple[int, int]] = None) -> Iterator[LabelledImage]:
    """Yields the labelled images of ``folder`` under ``protocol``, sorted by name.

    Args:
        size: optional ``(width, height)``; images are resized with area
            interpolation and labels by :func:`resize_labels`.
    """
    p = get_protocol(protocol)
    if size is not None:
        size = _size(size)
    pairs = find_pairs(folder, p.label_suffixes)
    if not pairs:
        raise FileNotFoundError(f"{folder}: no image with a _gt.png or _labels.png label file")
    for img_path, lab_path in pairs:
        img = read_image(img_path)
        lab = read_label_image(lab_path)
        if lab.shape != img.shape[:2]:
            raise ValueError(f"{lab_path}: label size {lab.shape} differs from the image's {img.shape[:2]}")
        if size is not None:
            import cv2

            w, h = size
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
            lab = resize_labels(lab, (w, h))
        pos, valid = ground_truth(lab, p)
        yield LabelledImage(img_path.stem, img, lab, pos, valid, img_path, lab_path)
