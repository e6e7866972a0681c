# Hand-written stub of the compiled module travrs._core (crates/trav-py).
# Checked against the module by tests/test_stubs.py (mypy.stubtest).

__version__: str

def set_num_threads(n: int) -> None: ...
def get_num_threads() -> int: ...

# TARTS matching (crates/trav-py/src/prototype.rs)
from typing import Any, Sequence

import numpy as np
import numpy.typing as npt

HANDCRAFTED_DIM: int
HANDCRAFTED_MEAN: list[float]
HANDCRAFTED_STD: list[float]

def match_superpixels(
    labels: npt.NDArray[np.int32],
    features: npt.NDArray[np.float32],
    prototypes: npt.NDArray[np.float32],
    alignment: str = "coverage",
    eta: float = 0.85,
    threshold: str = "valley",
    weighting: str = "superpixel",
) -> dict[str, Any]: ...
def superpixel_features(
    labels: npt.NDArray[np.int32],
    features: npt.NDArray[np.float32],
    alignment: str = "coverage",
    eta: float = 0.85,
) -> npt.NDArray[np.float32]: ...
def reference_prototypes(
    grids: Sequence[npt.NDArray[np.float32]], n_prototypes: int = 1, max_iter: int = 100
) -> npt.NDArray[np.float32]: ...
def handcrafted_features(
    image: npt.NDArray[np.uint8], rows: int, cols: int, standardise: bool = True
) -> npt.NDArray[np.float32]: ...
