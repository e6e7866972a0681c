"""The two pipelines as the commands run them: building the segmenters from
command-line options, and TARTS's online adaptation with what the pictures
need (the chosen past view and the footprint in it)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ._common import UsageError

#: Side of the patches of the backbones (HandcraftedBackbone, DINOv3 ViT-S/16).
PATCH = 16


def missing_file(option: str, path: Any) -> UsageError:
    """The usage error of ``option`` naming a file that is not there, a
    folder where a file is expected (both raise FileNotFoundError below) or
    a link that leads nowhere, in the words of the inputs' check."""
    from ..sources import missing_input

    return UsageError(f"{option}: {missing_input(Path(path))}")


def make_backbone(model: Optional[str], patch_size: int = PATCH) -> Any:
    """``OnnxBackbone(model)`` or, with no model, the weights-free
    ``HandcraftedBackbone``; a missing or broken model is a usage error."""
    from .. import HandcraftedBackbone, OnnxBackbone

    if model is None:
        return HandcraftedBackbone(patch_size)
    try:
        return OnnxBackbone(model, patch_size=patch_size)
    except FileNotFoundError:
        raise missing_file("--model", model) from None
    except ImportError as e:
        raise UsageError(f"--model: {e}") from None
    except ValueError as e:
        raise UsageError(f"--model: {e}") from None


def reference_from_window(image: np.ndarray) -> Tuple[np.ndarray, Tuple[int, int, int, int]]:
    """The default TARTS reference: the crop of the frame under the generative
    model's safe window (``paper_safe_window``: W/3 × H/8 at the bottom
    centre), grown to at least one patch on each side. Returns the crop and
    its box ``(x, y, w, h)``."""
    from .. import paper_safe_window

    H, W = image.shape[:2]
    x, y, w, h = paper_safe_window(H, W)
    w, h = max(w, min(PATCH, W)), max(h, min(PATCH, H))
    x, y = min(x, W - w), min(y, H - h)
    return np.ascontiguousarray(image[y:y + h, x:x + w]), (x, y, w, h)


def make_tarts(backbone: Any, reference: np.ndarray, n_segments: int, compactness: float, threshold: str,
               about: str = "--reference") -> Any:
    """The TARTS segmenter; an error in its construction (the parameters are
    checked before, so it is the reference's) is a usage error about
    ``about``: the option, or the frame whose window is the reference."""
    from .. import PrototypeSegmenter

    try:
        return PrototypeSegmenter(backbone, reference, n_segments=n_segments, compactness=compactness, threshold=threshold)
    except (TypeError, ValueError) as e:
        raise UsageError(f"{about}: {e}") from None


@dataclass
class AdaptationEvent:
    """An update of the prototype that was applied at this frame, with the
    chosen past view's image and the footprint's mask in it, and the path
    (world ``x, y, yaw`` poses, as thinned by the adapter) whose footprint
    it is."""

    update: Any  # travrs.AdapterUpdate
    past_image: Optional[np.ndarray]
    footprint: Optional[np.ndarray]
    width: float = 0.5  # the robot's, metres
    length: float = 0.0
    path: Optional[np.ndarray] = None


class Adaptation:
    """``travrs.OnlineAdapter`` plus the little bookkeeping the pictures need:
    the images of the views in the trajectory memory (to draw the chosen past
    view) and the poses of the path (to project the footprint into it)."""

    def __init__(self, segmenter: Any, T_base_camera: np.ndarray, width: float, length: float,
                 camera: Any = None, keep_images: bool = True, **kw: Any) -> None:
        from .. import OnlineAdapter

        self.adapter = OnlineAdapter(segmenter, T_base_camera, width, length, camera=camera, **kw)
        self.keep_images = keep_images
        self._images: Dict[int, np.ndarray] = {}

    def step(self, image: np.ndarray, pose: np.ndarray, camera: Any = None, stamp: Optional[float] = None
             ) -> Tuple[Any, Optional[AdaptationEvent]]:
        from .. import _core

        ad = self.adapter
        n_before = ad.logged
        next_node = ad.memory.next_index
        result = ad.step(image, pose, camera=camera, stamp=stamp)
        event = None
        logged = ad.logged - n_before  # entries this step added (the log may have been cut back)
        new = ad.updates[-logged:] if logged else []
        applied = [u for u in new if u.applied]
        if applied:
            u = applied[-1]
            past, fp = None, None
            path = ad.last_path
            if path is None:  # set by the update that logged `u`, in this step
                raise RuntimeError("OnlineAdapter logged an applied update without its footprint path")
            node = next((n for n in ad.memory if n.index == u.node), None)
            if node is not None:
                fp, _ = _core.project_footprint(node.camera, node.T_world_camera, path, ad.width, ad.length,
                                                sample_spacing=ad.sample_spacing)
                past = self._images.get(int(node.index))
            event = AdaptationEvent(u, past, fp, ad.width, ad.length, path)
        if self.keep_images and ad.memory.next_index > next_node:  # this frame became a node
            self._images[next_node] = image
            alive = {n.index for n in ad.memory}
            for k in [k for k in self._images if k not in alive]:
                del self._images[k]
        return result, event


def check_camera(value: Optional[str]) -> Any:
    """Reads ``--camera FILE[:camN]``: a calibration file of any format
    ``travrs.Camera.from_file`` knows; ``:camN`` names one camera of a Kalibr
    chain (a path that itself ends so is taken whole when it exists)."""
    if value is None:
        return None
    import re

    from ..camera import Camera

    path, name = value, None
    head, sep, tail = value.rpartition(":")
    if sep and head and re.fullmatch(r"cam[0-9]+", tail) and not Path(value).exists():
        path, name = head, tail
    try:
        return Camera.from_file(path, name)
    except FileNotFoundError:
        raise missing_file("--camera", path) from None
    except (ValueError, TypeError) as e:
        msg = str(e).replace("say which one (camera=...)", f"name one: --camera {path}:cam0")
        raise UsageError(f"--camera: {msg}") from None


def check_reference(path: Optional[str]) -> Optional[np.ndarray]:
    """Reads ``--reference`` (any size of at least one patch: TARTS averages
    its patch features, so it is used as it is, never resized), checked as
    an input image is (``travrs.sources.read_checked_image``: the same
    verdict on a damaged file), the option named before it."""
    if path is None:
        return None
    from ..sources import InputError, read_checked_image

    p = Path(path)
    try:
        img = read_checked_image(p)
    except InputError as e:
        raise UsageError(f"--reference: {e}") from None
    if img.shape[0] < PATCH or img.shape[1] < PATCH:
        raise UsageError(
            f"--reference: {p} is {img.shape[1]}×{img.shape[0]}, smaller than one {PATCH}×{PATCH} patch"
        )
    return img
