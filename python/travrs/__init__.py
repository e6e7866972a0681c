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

from ._core import __version__, felzenszwalb, get_num_threads, memory_info, release_memory, set_num_threads, slic
from .backbones import HandcraftedBackbone, OnnxBackbone
from .prototype import PrototypeResult, PrototypeSegmenter
from ._core import (
    check_rigid_transform,
    footprint_polygons,
    footprint_sample_points,
    masked_mean,
    patch_coverage,
    patch_mask,
    project_footprint,
    visible_fraction,
)
from ._core import (
    descriptor_bins,
    fit_generative_model,
    g_statistic,
    generative_log_ratio,
    paint_superpixels,
    row_prior,
    superpixel_histograms,
    traversability_cues,
)
from .camera import Camera
from .generative import CUES, GenerativeResult, GenerativeSegmenter, paper_safe_window
from .trajectory import (
    TrajectoryMemory,
    TrajectoryNode,
    Viewpoint,
    forward_camera_mount,
    world_from_base,
)

__all__ = [
    "__version__",
    "HandcraftedBackbone",
    "OnnxBackbone",
    "PrototypeResult",
    "PrototypeSegmenter",
    "felzenszwalb",
    "get_num_threads",
    "memory_info",
    "release_memory",
    "set_num_threads",
    "slic",
    # generative traversability model (Sapienza & Camilleri)
    "CUES",
    "GenerativeResult",
    "GenerativeSegmenter",
    "descriptor_bins",
    "fit_generative_model",
    "g_statistic",
    "generative_log_ratio",
    "paint_superpixels",
    "paper_safe_window",
    "row_prior",
    "superpixel_histograms",
    "traversability_cues",
    # footprint supervision (TARTS §3.5)
    "Camera",
    "TrajectoryMemory",
    "TrajectoryNode",
    "Viewpoint",
    "check_rigid_transform",
    "footprint_polygons",
    "footprint_sample_points",
    "forward_camera_mount",
    "masked_mean",
    "patch_coverage",
    "patch_mask",
    "project_footprint",
    "visible_fraction",
    "world_from_base",
]

# online adaptation (TARTS §3.5) and synthetic sequences (travrs.rosbag is imported on demand)
from . import synth  # noqa: E402
from .adapter import AdapterUpdate, OnlineAdapter  # noqa: E402

__all__ += ["AdapterUpdate", "OnlineAdapter", "synth"]
