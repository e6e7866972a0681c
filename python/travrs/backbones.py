"""Backbones: ``image (H×W×3 uint8 RGB) -> features (h×w×D float32)``.

TARTS (§3.2) takes dense patch features from a DINO-trained ViT. travrs runs
such a model through onnxruntime (:class:`OnnxBackbone`) or, with no model at
all, computes handcrafted patch descriptors in Rust
(:class:`HandcraftedBackbone`). Any callable with the same contract and a
``patch_size`` attribute works wherever a backbone is expected (a torch
module wrapped in a function, a TensorRT engine, ...).

**The patch grid.** A backbone with patch size ``p`` gives an ``H×W`` image the
grid ``h = max(1, round(H / p))``, ``w = max(1, round(W / p))`` (halves round
up), which :func:`grid_shape` computes; cell ``(i, j)`` describes rows
``[i·H/h, (i+1)·H/h)`` and columns ``[j·W/w, (j+1)·W/w)`` of the image.
Images smaller than one patch on a side are rejected (``ValueError``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _args, _core

__all__ = [
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "grid_shape",
    "check_image",
    "OnnxBackbone",
    "HandcraftedBackbone",
]

#: ImageNet statistics used by DINOv2 and DINOv3 (web-image models).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)

ProviderSpec = Union[str, Tuple[str, Dict[str, Any]]]


def check_image(image: Any, name: str = "image") -> np.ndarray:
    """Returns ``image`` as a C-contiguous ``H×W×3`` uint8 array.

    Raises:
        TypeError: not an array, or not uint8.
        ValueError: not ``H×W×3``, or empty.
    """
    if not isinstance(image, np.ndarray):
        raise TypeError(f"{name}: expected a uint8 array of shape (H, W, 3) (RGB), got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(f"{name}: expected a uint8 array of shape (H, W, 3) (RGB), got dtype {image.dtype}")
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"{name}: expected a uint8 array of shape (H, W, 3) (RGB), got shape {image.shape}")
    return np.ascontiguousarray(image)


def grid_shape(height: int, width: int, patch_size: int) -> Tuple[int, int]:
    """The patch grid ``(h, w)`` of an ``height×width`` image: each side divided
    by the patch size and rounded to the nearest integer (halves up).

    Raises:
        ValueError: a side shorter than one patch, or ``patch_size < 1``.
        TypeError: a ``patch_size`` that is not an integer (1.5 was taken as 1).
    """
    p = _args.integer("patch_size", patch_size, 1)
    if height < p or width < p:
        raise ValueError(
            f"image: expected at least one patch ({p}x{p} pixels), got {height}x{width}; "
            "an image smaller than a patch has no patch features"
        )
    return int(height // p + (2 * (height % p) >= p)), int(width // p + (2 * (width % p) >= p))


class HandcraftedBackbone:
    """Weights-free patch features on the ViT grid, computed in Rust.

    Each cell of the grid of :func:`grid_shape` gets ``D = 25`` values: CIELAB
    mean (3) and standard deviation (3), an 8-bin magnitude-weighted
    gradient-orientation histogram of ``L`` (Sobel), the mean gradient
    magnitude (1) and a 10-class rotation-invariant uniform LBP histogram,
    then standardised per dimension with the mean and standard deviation
    each value has under a data-free model of its range (a colour drawn
    uniformly from the sRGB cube; histograms uniform on the simplex), so
    that no dimension dominates the cosine and no common offset remains;
    no image set enters the constants. docs/tarts.md has the table. No resizing: the cells are real-valued
    rectangles of the original image.

    It stands in for the DINO ViT of TARTS §3.2 so that the pipeline, its
    tests and its benchmarks run with no model.
    """

    dim = int(_core.HANDCRAFTED_DIM)

    def __init__(self, patch_size: int = 16) -> None:
        self.patch_size = _args.integer("patch_size", patch_size, 1, 2**31 - 1)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        img = check_image(image)
        h, w = grid_shape(img.shape[0], img.shape[1], self.patch_size)
        return _core.handcrafted_features(img, h, w)

    def __repr__(self) -> str:
        return f"HandcraftedBackbone(patch_size={self.patch_size})"


def _import_onnxruntime():
    try:
        import onnxruntime
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "OnnxBackbone needs onnxruntime: `pip install travrs[onnx]` (CPU), or install your platform's "
            "onnxruntime-gpu build (e.g. NVIDIA's wheel on Jetson)"
        ) from e
    return onnxruntime


def _resolve_providers(providers: Union[None, str, Sequence[ProviderSpec]], available: List[str]) -> List[ProviderSpec]:
    if providers is None or providers == "cpu":
        return ["CPUExecutionProvider"]
    if providers == "cuda":
        providers = ["CUDAExecutionProvider", "CPUExecutionProvider"]
    elif isinstance(providers, str):
        providers = [providers]
    out = list(providers)
    for p in out:
        name = p[0] if isinstance(p, tuple) else p
        if name not in available:
            hint = (
                " Install onnxruntime-gpu (with a CUDA matching its release notes) instead of onnxruntime, "
                "or use providers='cpu'."
                if name == "CUDAExecutionProvider"
                else ""
            )
            raise ValueError(
                f"providers: {name} is not available in this onnxruntime build "
                f"(available: {', '.join(available)}).{hint}"
            )
    return out


def _dim(d: Any) -> Optional[int]:
    """An ONNX dimension as an int, or None when symbolic / unknown."""
    return d if isinstance(d, int) and d > 0 else None


class OnnxBackbone:
    """A DINO-style ViT exported to ONNX, run by onnxruntime (TARTS §3.2).

    Preprocessing (the DINOv2/DINOv3 convention): RGB → ``[0, 1]`` →
    ``(x − mean) / std`` with the ImageNet statistics; each side resized to
    the nearest multiple of the patch size, keeping the aspect ratio (the
    grid of :func:`grid_shape`; no resize when both sides already are
    multiples); OpenCV ``INTER_AREA`` when neither side grows, else
    ``INTER_LINEAR`` (half-pixel centres); NCHW float32 of batch 1 in. (The
    authors' code squashes every frame to 480×480; travrs keeps the aspect.)

    Output: the model's first output (or ``output_name``), either tokens
    ``(1, N, D)``, of which the first ``num_prefix_tokens`` (CLS and register
    tokens) are dropped and the remaining ``h·w`` reshaped row-major to
    ``(h, w, D)``, or a grid ``(1, D, h, w)``, transposed. ``num_prefix_tokens``
    is taken, in order, from the argument, the model's metadata
    ``travrs.num_prefix_tokens`` (written by :func:`travrs.export.export_dino`),
    or ``N − h·w``.

    Args:
        path: the ``.onnx`` file.
        patch_size: the ViT's patch size (16 for DINOv3 ViT-S/16, 14 for
            DINOv2 ViT-S/14); must agree with ``travrs.patch_size`` metadata
            when the model has it.
        num_prefix_tokens: CLS + register tokens before the patch tokens.
        providers: ``None`` or ``"cpu"`` (default), ``"cuda"`` (CUDA, with
            CPU for the operators CUDA lacks; a ``ValueError`` when this
            onnxruntime has no CUDA provider), or an onnxruntime provider list.
        input_name, output_name: which input / output to use (default: first).

    Raises:
        ImportError: onnxruntime is not installed (``pip install travrs[onnx]``).
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is not an ONNX model onnxruntime can load, its
            input is not ``(1, 3, H, W)`` float, its output is not rank 3 or 4,
            a requested provider is unavailable, or a named input/output is
            missing; every message names the file.
    """

    def __init__(
        self,
        path: Union[str, "os.PathLike[str]"],
        patch_size: int = 16,
        num_prefix_tokens: Optional[int] = None,
        providers: Union[None, str, Sequence[ProviderSpec]] = None,
        input_name: Optional[str] = None,
        output_name: Optional[str] = None,
    ) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"ONNX model not found: {self.path}")
        if int(patch_size) < 1:
            raise ValueError(f"patch_size: expected an integer >= 1, got {patch_size}")
        if num_prefix_tokens is not None and int(num_prefix_tokens) < 0:
            raise ValueError(f"num_prefix_tokens: expected an integer >= 0, got {num_prefix_tokens}")
        self.patch_size = int(patch_size)
        ort = _import_onnxruntime()
        self.providers = _resolve_providers(providers, list(ort.get_available_providers()))
        opts = ort.SessionOptions()
        opts.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(str(self.path), sess_options=opts, providers=self.providers)
        except Exception as e:  # onnxruntime raises its own pybind exception types
            raise ValueError(f"{self.path}: not an ONNX model that onnxruntime can load ({type(e).__name__}: {e})") from None
        requested = [p[0] if isinstance(p, tuple) else p for p in self.providers]
        active = list(self.session.get_providers())
        missing = [p for p in requested if p != "CPUExecutionProvider" and p not in active]
        if missing:  # onnxruntime falls back to the CPU silently when a provider fails to start
            raise ValueError(
                f"providers: {', '.join(missing)} is available in this onnxruntime but could not be started for "
                f"{self.path} (session runs on {active}); check the CUDA / cuDNN versions its release needs"
            )
        self._input = self._pick(self.session.get_inputs(), input_name, "input")
        self._output = self._pick(self.session.get_outputs(), output_name, "output")
        self.input_name, self.output_name = self._input.name, self._output.name
        shape = list(self._input.shape or [])
        if len(shape) != 4 or (_dim(shape[1]) not in (None, 3)) or (_dim(shape[0]) not in (None, 1)):
            raise ValueError(
                f"{self.path}: input {self.input_name!r} must be an image batch (1, 3, H, W), got shape {shape}"
            )
        if self._input.type not in ("tensor(float)", "tensor(float16)"):
            raise ValueError(f"{self.path}: input {self.input_name!r} must be float32 or float16, got {self._input.type}")
        self._input_dtype = np.float16 if self._input.type == "tensor(float16)" else np.float32
        self.fixed_size = (_dim(shape[2]), _dim(shape[3]))
        out_shape = self._output.shape
        if out_shape is not None and len(out_shape) not in (3, 4):
            raise ValueError(
                f"{self.path}: output {self.output_name!r} must be tokens (1, N, D) or a grid (1, D, h, w), "
                f"got shape {list(out_shape)}"
            )
        meta = self.session.get_modelmeta().custom_metadata_map or {}
        if "travrs.patch_size" in meta and int(meta["travrs.patch_size"]) != self.patch_size:
            raise ValueError(
                f"{self.path}: the model was exported with patch_size {meta['travrs.patch_size']} "
                f"(metadata), got patch_size={self.patch_size}"
            )
        if num_prefix_tokens is None and "travrs.num_prefix_tokens" in meta:
            num_prefix_tokens = int(meta["travrs.num_prefix_tokens"])
        self.num_prefix_tokens = None if num_prefix_tokens is None else int(num_prefix_tokens)

    def _pick(self, args: Sequence[Any], name: Optional[str], what: str) -> Any:
        if not args:
            raise ValueError(f"{self.path}: the model has no {what}")
        if name is None:
            return args[0]
        for a in args:
            if a.name == name:
                return a
        raise ValueError(f"{what}_name: {self.path} has no {what} {name!r} (it has {[a.name for a in args]})")

    def grid_shape(self, height: int, width: int) -> Tuple[int, int]:
        """The ``(h, w)`` patch grid this backbone gives an ``height×width`` image."""
        return grid_shape(height, width, self.patch_size)

    def preprocess(self, image: np.ndarray) -> np.ndarray:
        """The ``(1, 3, h·p, w·p)`` tensor fed to the model (see the class docs).

        Raises:
            ValueError: an image smaller than one patch, or one whose resized
                size differs from a model with a fixed input size (the
                image's size does not *match* the backbone; export the model
                with dynamic height and width, or resize the image to the
                model's size first).
        """
        img = check_image(image)
        hh, ww = img.shape[:2]
        h, w = self.grid_shape(hh, ww)
        th, tw = h * self.patch_size, w * self.patch_size
        fh, fw = self.fixed_size
        if (fh is not None and fh != th) or (fw is not None and fw != tw):
            raise ValueError(
                f"image: a {hh}x{ww} image is resized to {th}x{tw} for patch size {self.patch_size}, but "
                f"{self.path} takes a fixed {fh or 'H'}x{fw or 'W'} input; export the model with dynamic "
                "height/width or resize the image to that size first"
            )
        if (th, tw) != (hh, ww):
            import cv2

            interp = cv2.INTER_AREA if (th <= hh and tw <= ww) else cv2.INTER_LINEAR
            img = cv2.resize(img, (tw, th), interpolation=interp)
        x = img.astype(np.float32) * np.float32(1.0 / 255.0)
        x -= np.asarray(IMAGENET_MEAN, np.float32)
        x /= np.asarray(IMAGENET_STD, np.float32)
        return np.ascontiguousarray(x.transpose(2, 0, 1)[None]).astype(self._input_dtype, copy=False)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        x = self.preprocess(image)
        h, w = x.shape[2] // self.patch_size, x.shape[3] // self.patch_size
        out = np.asarray(self.session.run([self.output_name], {self.input_name: x})[0])
        return self._to_grid(out, h, w)

    def _to_grid(self, out: np.ndarray, h: int, w: int) -> np.ndarray:
        if out.ndim == 3 and out.shape[0] == 1:
            n = out.shape[1]
            prefix = self.num_prefix_tokens if self.num_prefix_tokens is not None else n - h * w
            if prefix < 0 or n != prefix + h * w:
                given = "" if self.num_prefix_tokens is None else f" and {self.num_prefix_tokens} prefix tokens"
                raise ValueError(
                    f"{self.path}: output {self.output_name!r} has {n} tokens, but a {h}x{w} patch grid{given} "
                    f"needs {h * w + max(prefix, 0)}; check patch_size ({self.patch_size}) and num_prefix_tokens"
                )
            grid = out[0, prefix:].reshape(h, w, out.shape[2])
        elif out.ndim == 4 and out.shape[0] == 1:
            if out.shape[2:] != (h, w):
                raise ValueError(
                    f"{self.path}: output {self.output_name!r} is a {out.shape[2]}x{out.shape[3]} grid, expected "
                    f"{h}x{w} for patch size {self.patch_size}"
                )
            grid = out[0].transpose(1, 2, 0)
        else:
            raise ValueError(
                f"{self.path}: output {self.output_name!r} must be tokens (1, N, D) or a grid (1, D, h, w), "
                f"got shape {out.shape}"
            )
        return np.ascontiguousarray(grid, dtype=np.float32)

    def __repr__(self) -> str:
        return f"OnnxBackbone({str(self.path)!r}, patch_size={self.patch_size}, providers={self.providers})"
