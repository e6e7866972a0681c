# Hand-written stub of the compiled module travrs._core (crates/trav-py).
# Checked against the module by tests/test_stubs.py (mypy.stubtest).

from typing import Optional

import numpy as np
from numpy.typing import NDArray

__version__: str

def set_num_threads(n: int) -> None: ...
def get_num_threads() -> int: ...
def slic(
    image: NDArray[np.uint8],
    n_segments: int = 400,
    compactness: float = 30.0,
    max_iter: int = 10,
    enforce_connectivity: bool = True,
    *,
    mask: Optional[NDArray[np.bool_]] = None,
    min_size_factor: float = 0.5,
    distance: str = "euclidean",
    subsample: int = 4,
    merge: str = "earlier",
) -> NDArray[np.int32]: ...
