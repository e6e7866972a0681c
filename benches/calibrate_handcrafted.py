"""Calibration constants of HandcraftedBackbone: the mean and standard
deviation of each (scaled, unstandardised) patch descriptor over every 16x16
patch of the static-traversability images (indoor and outdoor scenes; not
used by the TARTS accuracy benchmark). Prints the Rust arrays for
crates/trav-core/src/patch_features.rs.

    .venv/bin/python benches/calibrate_handcrafted.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import data_dir  # noqa: E402

from travrs import _core  # noqa: E402
from travrs.backbones import grid_shape  # noqa: E402
from travrs.io import list_images, read_image  # noqa: E402


def main() -> None:
    root = data_dir()
    if root is None:
        sys.exit("evaluation data not found: set TRAVRS_DATA")
    feats = []
    for p in list_images(root / "static-traversability"):
        if p.stem.endswith("_gt"):
            continue
        img = read_image(p)
        h, w = grid_shape(img.shape[0], img.shape[1], 16)
        feats.append(_core.handcrafted_features(img, h, w, False).reshape(-1, _core.HANDCRAFTED_DIM))
    f = np.concatenate(feats).astype(np.float64)
    print(f"// {len(feats)} images, {len(f)} patches")
    for name, v in (("CALIBRATION_MEAN", f.mean(0)), ("CALIBRATION_STD", f.std(0))):
        print(f"pub const {name}: [f32; DIM] = [{', '.join(f'{x:.4}' for x in v)}];")


if __name__ == "__main__":
    main()
