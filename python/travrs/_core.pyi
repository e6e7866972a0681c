# Hand-written stub of the compiled module travrs._core (crates/trav-py).
# Checked against the module by tests/test_stubs.py (mypy.stubtest).

import numpy as np
import numpy.typing as npt

__version__: str

def set_num_threads(n: int) -> None: ...
def get_num_threads() -> int: ...
def felzenszwalb(
    image: npt.NDArray[np.uint8],
    sigma: float = 0.5,
    k: float = 100.0,
    min_size: int = 100,
    grey: bool = False,
) -> npt.NDArray[np.int32]: ...
