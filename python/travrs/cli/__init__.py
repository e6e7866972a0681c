"""The ``travrs`` command line.

Commands (``travrs COMMAND --help`` for each):

* ``demo`` — both methods on the built-in synthetic drive, scored, with plots;
* ``segment`` — segment images, a folder, a video or a ROS bag;
* ``eval`` — score predicted masks against ground truth (and ROC curves);
* ``bench`` — per-stage timings of both pipelines beside the installed peers;
* ``export-dino`` — write an ONNX backbone from a local DINOv2/DINOv3 checkpoint.

Exit codes: 0 done; 2 bad usage or input (a one-line message naming the file
or option); 1 an internal error (a short message and where the traceback
was written; ``--debug`` prints it); 130 on Ctrl-C, 143 on SIGTERM, 129 on
SIGHUP; 141 (quietly) when stdout is a closed pipe. Every file is written
under a temporary name and renamed, so an interrupted run leaves no
half-written file.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ._common import (EXIT_INTERNAL, EXIT_OK, EXIT_USAGE, Console, UsageError, add_common_options, check_outputs,
                      run_guarded, stdout_failed)

__all__ = ["main", "build_parser", "UsageError", "EXIT_OK", "EXIT_INTERNAL", "EXIT_USAGE"]


def _export_dino(args: argparse.Namespace, console: Console) -> int:
    from pathlib import Path

    from ..export import export_dino

    out = Path(args.output)
    check_outputs("output", [out], inputs=[Path(args.checkpoint)])  # before torch loads anything
    try:
        out = export_dino(args.checkpoint, out, model_name=args.timm_model, size=(args.height, args.width), opset=args.opset)
    except (ImportError, FileNotFoundError, ValueError) as e:  # export_dino's model_name is --timm-model here
        msg = str(e)
        raise UsageError("--timm-model" + msg[len("model_name"):] if msg.startswith("model_name:") else msg) from None
    console.print(out)
    console.emit_json({"output": str(out)})
    return EXIT_OK


def _add_export(sub: argparse._SubParsersAction) -> None:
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
    add_common_options(ex, threads=False)  # torch traces the model: no Rust kernel runs
    ex.set_defaults(func=_export_dino, command="export-dino")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``travrs`` command."""
    from . import bench, demo, evaluate, segment

    parser = argparse.ArgumentParser(
        prog="travrs",
        description="Monocular traversability segmentation: the generative safe-window model and TARTS.",
        epilog="Start with: travrs demo",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    demo.add_parser(sub)
    segment.add_parser(sub)
    evaluate.add_parser(sub)
    bench.add_parser(sub)
    _add_export(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``travrs`` command; returns the exit code."""
    parser = build_parser()
    try:  # --version: stdout may be a closed pipe (argparse's own --help swallows that error and exits 0)
        args = parser.parse_args(argv)
        if args.version:
            from .. import __version__

            print(__version__, flush=True)
            return EXIT_OK
        if getattr(args, "func", None) is None:
            parser.print_help()
            sys.stdout.flush()
            return EXIT_OK
    except OSError as e:
        return stdout_failed("travrs", e)
    return run_guarded(args.command, args.func, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
