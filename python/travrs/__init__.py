"""travrs: which parts of a camera image a mobile robot can drive on.

Two published methods with a Rust core:

* the generative traversability model (Sapienza & Camilleri): a safe window,
  superpixel histograms, the G-statistic and a truncated-exponential mixture
  fitted online by EM;
* TARTS (Shi & Zeng): DINO patch features, a reference prototype, SLIC
  superpixels, valley-emphasis Otsu and footprint-driven prototype updates.

Images are NumPy arrays, ``H×W×3`` uint8 RGB (the NumPy/PIL convention).
"""

from __future__ import annotations

from ._core import __version__, get_num_threads, set_num_threads

__all__ = [
    "__version__",
    "get_num_threads",
    "set_num_threads",
]

from . import synth  # noqa: E402  (NumPy only; synthetic sequences)

__all__ += ["synth"]
