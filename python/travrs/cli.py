"""The ``travrs`` command line."""

from __future__ import annotations

import argparse
import sys
from typing import Sequence


def _export_dino(args: argparse.Namespace) -> int:
    from .export import export_dino

    try:
        out = export_dino(args.checkpoint, args.output, model_name=args.timm_model, size=(args.height, args.width), opset=args.opset)
    except (ImportError, FileNotFoundError, ValueError) as e:
        print(f"travrs export-dino: {e}", file=sys.stderr)
        return 2
    print(out)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``travrs`` command."""
    parser = argparse.ArgumentParser(prog="travrs", description=__doc__)
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command")
    ex = sub.add_parser(
        "export-dino",
        help="write an ONNX backbone from a local DINOv2/DINOv3 checkpoint (needs torch)",
        description="Export a local DINOv2/DINOv3 ViT (Hugging Face directory, or timm state dict with "
        "--timm-model) to ONNX for travrs.OnnxBackbone. Nothing is downloaded.",
    )
    ex.add_argument("checkpoint", help="Hugging Face model directory or timm state-dict file")
    ex.add_argument("output", help="the .onnx file to write")
    ex.add_argument("--timm-model", default=None, help="timm model name for a state dict, e.g. vit_small_patch16_dinov3.lvd1689m")
    ex.add_argument("--height", type=int, default=480, help="height of the traced example image (default 480)")
    ex.add_argument("--width", type=int, default=640, help="width of the traced example image (default 640)")
    ex.add_argument("--opset", type=int, default=17, help="ONNX opset (default 17)")
    ex.set_defaults(func=_export_dino)
    args = parser.parse_args(argv)
    from . import __version__

    if args.version:
        print(__version__)
        return 0
    if getattr(args, "func", None) is not None:
        return int(args.func(args))
    parser.print_help()
    return 0


if __name__ == "__main__":
    sys.exit(main())
