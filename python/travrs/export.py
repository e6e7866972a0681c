"""Export a DINOv2 / DINOv3 ViT to the ONNX file :class:`travrs.OnnxBackbone` runs.

For users who have torch and the weights **locally**; nothing is downloaded
(offline flags are set and only local paths are accepted). Two sources:

* a Hugging Face model directory (``config.json`` + weights), loaded with
  ``transformers.AutoModel.from_pretrained(path, local_files_only=True)``:
  ``facebook/dinov2-small``, ``facebook/dinov2-with-registers-small``,
  ``facebook/dinov3-vits16-pretrain-lvd1689m`` downloaded beforehand;
* a timm state dict (``.pth``, ``.pt``, ``.bin`` or ``.safetensors``) with the
  timm model name, e.g. ``vit_small_patch14_dinov2.lvd142m``,
  ``vit_small_patch14_reg4_dinov2.lvd142m`` or
  ``vit_small_patch16_dinov3.lvd1689m``.

The ONNX graph takes ``image`` ``(1, 3, H, W)`` float32 (ImageNet-normalised,
``H, W`` multiples of the patch size, declared dynamic) and returns
``tokens`` ``(1, N, D)``: the final-norm token sequence, CLS and register
tokens first. The metadata ``travrs.patch_size`` and
``travrs.num_prefix_tokens`` tell :class:`~travrs.OnnxBackbone` how to read it.

Needs the optional extra ``pip install travrs[export]`` (torch, onnx, and
transformers or timm for the chosen source).
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path
from typing import Any, Optional, Tuple, Union

from .backbones import grid_shape
from .io import PartFile

__all__ = ["export_dino"]

PathLike = Union[str, "os.PathLike[str]"]
_STATE_SUFFIXES = (".pth", ".pt", ".bin", ".safetensors")


def _offline() -> None:
    for k in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE", "HF_DATASETS_OFFLINE"):
        os.environ[k] = "1"


def _import_torch():
    try:
        import torch
    except ImportError as e:
        raise ImportError(
            "export_dino needs torch and onnx: `pip install travrs[export]` (plus transformers or timm)"
        ) from e
    return torch


def _load_hf(path: Path) -> Tuple[Any, int, int]:
    try:
        from transformers import AutoConfig, AutoModel
    except ImportError as e:
        raise ImportError(f"{path} is a Hugging Face model directory: `pip install transformers`") from e
    config = AutoConfig.from_pretrained(str(path), local_files_only=True)
    model = AutoModel.from_pretrained(str(path), local_files_only=True)
    patch = int(getattr(config, "patch_size", 16))
    prefix = 1 + int(getattr(config, "num_register_tokens", 0) or 0)

    def tokens(m: Any, x: Any) -> Any:
        return m(pixel_values=x).last_hidden_state

    return (model, tokens), patch, prefix


def _load_timm(path: Path, model_name: str) -> Tuple[Any, int, int]:
    try:
        import timm
    except ImportError as e:
        raise ImportError(f"{path} is a state dict: `pip install timm` and pass the timm model name") from e
    torch = _import_torch()
    model = timm.create_model(model_name, pretrained=False, num_classes=0, dynamic_img_size=True)
    if path.suffix == ".safetensors":
        from safetensors.torch import load_file

        state = load_file(str(path))
    else:
        state = torch.load(str(path), map_location="cpu", weights_only=True)
    if isinstance(state, dict) and "model" in state and isinstance(state["model"], dict):
        state = state["model"]
    missing, unexpected = model.load_state_dict(state, strict=False)
    missing = [k for k in missing if not k.startswith("head")]
    if missing:
        raise ValueError(f"{path}: the state dict does not fit {model_name} (missing {missing[:5]}...)")
    ps = model.patch_embed.patch_size
    patch = int(ps[0] if isinstance(ps, (tuple, list)) else ps)
    prefix = int(getattr(model, "num_prefix_tokens", 1))

    def tokens(m: Any, x: Any) -> Any:
        return m.forward_features(x)

    return (model, tokens), patch, prefix


def export_dino(
    checkpoint: PathLike,
    output: PathLike,
    model_name: Optional[str] = None,
    size: Tuple[int, int] = (480, 640),
    opset: int = 17,
) -> Path:
    """Writes ``output`` (ONNX) from a local DINOv2/DINOv3 ViT checkpoint.

    Args:
        checkpoint: a Hugging Face model directory, or a timm state-dict file
            (then ``model_name`` is required).
        output: the ``.onnx`` file to write (atomically).
        model_name: the timm model name for a state dict.
        size: ``(height, width)`` of the example image traced; rounded to the
            patch grid. Height and width are exported as dynamic axes.
        opset: ONNX opset.

    Returns:
        The path written.

    Raises:
        ImportError: torch / onnx / transformers / timm missing.
        FileNotFoundError: ``checkpoint`` does not exist.
        ValueError: a state dict without ``model_name``, or one that does not
            fit the model; ``model_name`` with a Hugging Face directory
            (which names its own model; it used to be ignored); ``output``
            is a folder.
    """
    _offline()
    src, out = Path(checkpoint), Path(output)
    if not src.exists():
        raise FileNotFoundError(f"checkpoint not found: {src}")
    if src.is_dir() and model_name:
        raise ValueError(f"model_name: has no effect with a Hugging Face model directory ({src.name} names its model "
                         "in its config.json); it names the model of a timm state dict")
    if out.is_dir():
        raise ValueError(f"output: {out} is a folder; expected the .onnx file to write")
    torch = _import_torch()
    import onnx

    if src.is_dir():
        (model, tokens), patch, prefix = _load_hf(src)
    elif src.suffix in _STATE_SUFFIXES:
        if not model_name:
            raise ValueError(f"model_name: a state dict ({src.name}) needs the timm model name, e.g. vit_small_patch16_dinov3.lvd1689m")
        (model, tokens), patch, prefix = _load_timm(src, model_name)
    else:
        raise ValueError(f"checkpoint: expected a Hugging Face model directory or a state dict {_STATE_SUFFIXES}, got {src}")
    model.eval()

    class Tokens(torch.nn.Module):  # type: ignore[name-defined,misc]
        def __init__(self, m: Any) -> None:
            super().__init__()
            self.m = m

        def forward(self, x: Any) -> Any:
            return tokens(self.m, x)

    h, w = grid_shape(int(size[0]), int(size[1]), patch)
    example = torch.zeros(1, 3, h * patch, w * patch)
    kwargs: dict = dict(
        input_names=["image"],
        output_names=["tokens"],
        dynamic_axes={"image": {2: "height", 3: "width"}, "tokens": {1: "tokens"}},
        opset_version=int(opset),
    )
    if "dynamo" in inspect.signature(torch.onnx.export).parameters:
        kwargs["dynamo"] = False
    with PartFile(out, ".part.onnx") as part:  # a failed or interrupted export leaves no part file
        tmp = str(part.tmp)
        with torch.no_grad():
            torch.onnx.export(Tokens(model), (example,), tmp, **kwargs)
        m = onnx.load(tmp)
        for k, v in (("travrs.patch_size", patch), ("travrs.num_prefix_tokens", prefix), ("travrs.source", src.name)):
            entry = m.metadata_props.add()
            entry.key, entry.value = k, str(v)
        onnx.save(m, tmp)
    return out
