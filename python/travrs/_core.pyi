# Hand-written stub of the compiled module travrs._core (crates/trav-py).
# Checked against the module by tests/test_stubs.py (mypy.stubtest).

from typing import Any, Dict, List, Optional, Sequence, Tuple, final

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike, NDArray
from typing_extensions import disjoint_base

__version__: str

def set_num_threads(n: int) -> None: ...
def get_num_threads() -> int: ...
def memory_info() -> dict[str, int]: ...
def release_memory() -> None: ...

# --- TARTS matching (crates/trav-py/src/prototype.rs) ---

HANDCRAFTED_DIM: int
HANDCRAFTED_CENTRE: list[float]
HANDCRAFTED_SCALE: list[float]

def match_superpixels(
    labels: npt.NDArray[np.int32],
    features: npt.NDArray[np.float32],
    prototypes: npt.NDArray[np.float32],
    alignment: str = "coverage",
    eta: float = 0.85,
    threshold: str = "valley",
    weighting: str = "superpixel",
) -> dict[str, Any]: ...
def segment_frame(
    image: npt.NDArray[np.uint8],
    features: npt.NDArray[np.float32],
    prototypes: npt.NDArray[np.float32],
    n_segments: int = 400,
    compactness: float = 30.0,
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
# --- footprint supervision (crates/trav-py/src/camera.rs, footprint.rs) ---

MAX_POSE_COORDINATE: float

@disjoint_base
class Camera:
    def __new__(
        cls,
        K: ArrayLike,
        width: int,
        height: int,
        distortion: Optional[ArrayLike] = None,
        model: str = "pinhole",
    ) -> Camera: ...
    @property
    def K(self) -> NDArray[np.float64]: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def distortion(self) -> NDArray[np.float64]: ...
    @property
    def model(self) -> str: ...
    @property
    def max_angle(self) -> float: ...
    def project(self, points_camera: ArrayLike) -> NDArray[np.float64]: ...
    def unproject(self, pixels: ArrayLike) -> NDArray[np.float64]: ...
    def rescaled(self, width: int, height: int) -> Any: ...
    def __reduce__(self) -> Tuple[Any, Tuple[Any, ...]]: ...
    def __eq__(self, value: object, /) -> bool: ...

def project_footprint(
    camera: Camera,
    T_world_camera: ArrayLike,
    path: ArrayLike,
    width: float,
    length: float = 0.0,
    *,
    sample_spacing: Optional[float] = None,
) -> Tuple[NDArray[np.bool_], float]: ...
def visible_fraction(
    camera: Camera,
    T_world_camera: ArrayLike,
    path: ArrayLike,
    width: float,
    length: float = 0.0,
    *,
    sample_spacing: Optional[float] = None,
) -> float: ...
def footprint_polygons(path: ArrayLike, width: float, length: float = 0.0) -> NDArray[np.float64]: ...
def footprint_sample_points(
    path: ArrayLike, width: float, length: float = 0.0, *, sample_spacing: Optional[float] = None
) -> NDArray[np.float64]: ...
def select_viewpoint(
    cameras: Sequence[Camera],
    T_world_cameras: ArrayLike,
    indices: Sequence[int],
    path: ArrayLike,
    width: float,
    length: float = 0.0,
    *,
    older_than: int,
    rho: float = 0.95,
    min_distance: float = 0.0,
    sample_spacing: Optional[float] = None,
) -> Optional[Tuple[int, float, float]]: ...
def patch_coverage(mask: NDArray[Any], grid_shape: Tuple[int, int]) -> NDArray[np.float64]: ...
def patch_mask(mask: NDArray[Any], grid_shape: Tuple[int, int], threshold: float = 0.5) -> NDArray[np.bool_]: ...
def masked_mean(features: NDArray[Any], mask: NDArray[Any]) -> Optional[NDArray[np.float32]]: ...
def check_rigid_transform(T: ArrayLike, name: str = "T") -> NDArray[np.float64]: ...

# --- generative traversability model (crates/trav-py/src/descriptors.rs,
#     dissimilarity.rs, generative.rs) ---

def descriptor_bins(image: NDArray[np.uint8]) -> Dict[str, NDArray[np.uint8]]: ...
def superpixel_histograms(
    image: NDArray[np.uint8],
    labels: NDArray[np.integer[Any]],
    safe_window: Optional[Tuple[int, int, int, int]] = None,
) -> Dict[str, Any]: ...
def g_statistic(s: ArrayLike, m: ArrayLike, floor: float = 1e-06) -> Any: ...
def traversability_cues(
    image: NDArray[np.uint8],
    labels: NDArray[np.integer[Any]],
    safe_window: Optional[Tuple[int, int, int, int]] = None,
    floor: float = 1e-06,
) -> NDArray[np.float64]: ...
def row_prior(rows: ArrayLike, lam: float, height: int) -> Any: ...
def fit_generative_model(
    cues: ArrayLike,
    sizes: ArrayLike,
    rows: Optional[ArrayLike] = None,
    height: Optional[int] = None,
    *,
    prior: Optional[ArrayLike] = None,
    use_cues: Optional[Sequence[bool]] = None,
    init: str = "fixed",
    seed: int = 0,
    window_overlap: Optional[ArrayLike] = None,
    rates: Optional[ArrayLike] = None,
    g_max: Optional[ArrayLike] = None,
    lam: Optional[float] = None,
    max_iter: int = 10,
    tol: float = 0.001,
    truncation: str = "mle",
    obstacle_rate: str = "free",
) -> Dict[str, Any]: ...
def generative_log_ratio(
    cues: ArrayLike,
    rates: ArrayLike,
    g_max: ArrayLike,
    rows: Optional[ArrayLike] = None,
    height: Optional[int] = None,
    lam: Optional[float] = None,
    *,
    prior: Optional[ArrayLike] = None,
    use_cues: Optional[Sequence[bool]] = None,
) -> NDArray[np.float64]: ...
def paint_superpixels(labels: NDArray[np.integer[Any]], values: ArrayLike, fill: float = 0.0) -> NDArray[np.float64]: ...

@final
class GenerativePipeline:
    def __new__(
        cls,
        *,
        cues: Optional[List[str]] = None,
        safe_window: Optional[Tuple[int, int, int, int]] = None,
        floor: float = 1e-06,
        max_iter: int = 10,
        tol: float = 0.001,
        truncation: str = "mle",
        obstacle_rate: str = "free",
        init: str = "fixed",
        seed: int = 0,
        temporal: bool = False,
        temporal_steps: int = 1,
        superpixels: str = "felzenszwalb",
        sigma: float = 0.5,
        k: float = 100.0,
        min_size: int = 100,
        grey: bool = False,
    ) -> GenerativePipeline: ...
    def run(
        self,
        image: NDArray[np.uint8],
        labels: Optional[NDArray[np.integer[Any]]] = None,
        superpixel_seconds: float = 0.0,
    ) -> Dict[str, Any]: ...
    def run_batch(self, images: Sequence[NDArray[np.uint8]]) -> List[Dict[str, Any]]: ...
    def reset(self) -> None: ...
    @property
    def state(self) -> Optional[Tuple[NDArray[np.float64], NDArray[np.float64], float]]: ...
    def set_state(
        self, rates: Optional[ArrayLike] = None, g_max: Optional[ArrayLike] = None, lam: Optional[float] = None
    ) -> None: ...

# --- superpixels (crates/trav-py/src/felzenszwalb.rs, slic.rs) ---

def felzenszwalb(
    image: NDArray[np.uint8],
    sigma: float = 0.5,
    k: float = 100.0,
    min_size: int = 100,
    grey: bool = False,
) -> NDArray[np.int32]: ...
def slic(
    image: NDArray[np.uint8],
    n_segments: int = 400,
    compactness: float = 30.0,
    max_iter: int = 10,
    enforce_connectivity: bool = True,
    *,
    mask: Optional[NDArray[np.bool_] | NDArray[np.uint8]] = None,
    min_size_factor: float = 0.5,
    distance: str = "euclidean",
    subsample: int = 4,
    merge: str = "earlier",
) -> NDArray[np.int32]: ...
