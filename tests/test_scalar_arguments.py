"""A scalar argument of a Rust function that has the wrong type or does not
fit names itself in the message, on every Python version
(crates/trav-py/src/args.rs).

pyo3 names such an argument only in a note, which needs Python 3.11; on 3.9
and 3.10 (Ubuntu 22.04, ROS 2 Humble, JetPack 6) the message was Python's
own, e.g. "'float' object cannot be interpreted as an integer".
"""

from __future__ import annotations

import inspect
import re
import sys

import numpy as np
import pytest

import travrs

IMG = np.zeros((24, 32, 3), np.uint8)
LABELS = np.zeros((24, 32), np.int32)
PATH = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
CAM = travrs.Camera(np.array([[30.0, 0, 16], [0, 30.0, 12], [0, 0, 1]]), 32, 24)
T = np.eye(4)
CUES = np.full((3, 2), 0.5)
FEATURES = np.ones((2, 2, 25), np.float32)
PROTOS = np.ones((1, 25), np.float32)
GP = travrs._core.GenerativePipeline

# (call, argument named in the message, exception type)
CASES = [
    (lambda: travrs.slic(IMG, n_segments=40.0), "n_segments", TypeError),
    (lambda: travrs.slic(IMG, n_segments=2**63), "n_segments", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: travrs.slic(IMG, compactness="30"), "compactness", TypeError),
    (lambda: travrs.slic(IMG, max_iter=None), "max_iter", TypeError),
    (lambda: travrs.slic(IMG, enforce_connectivity="no"), "enforce_connectivity", TypeError),
    (lambda: travrs.slic(IMG, min_size_factor=[0.5]), "min_size_factor", TypeError),
    (lambda: travrs.slic(IMG, distance=1), "distance", TypeError),
    (lambda: travrs.slic(IMG, subsample=1.5), "subsample", TypeError),
    (lambda: travrs.slic(IMG, merge=None), "merge", TypeError),
    (lambda: travrs.felzenszwalb(IMG, sigma="0.5"), "sigma", TypeError),
    (lambda: travrs.felzenszwalb(IMG, k=None), "k", TypeError),
    (lambda: travrs.felzenszwalb(IMG, min_size=1.5), "min_size", TypeError),
    (lambda: travrs.felzenszwalb(IMG, grey="no"), "grey", TypeError),
    (lambda: travrs.superpixel_histograms(IMG, LABELS, safe_window=(0, 0, 4)), "safe_window", ValueError),
    (lambda: travrs.traversability_cues(IMG, LABELS, floor="x"), "floor", TypeError),
    (lambda: travrs.g_statistic(np.full((1, 4), 0.25), np.full(4, 0.25), floor=None), "floor", TypeError),
    (lambda: travrs.row_prior(np.zeros(3), "1", 24), "lam", TypeError),
    (lambda: travrs.row_prior(np.zeros(3), 1.0, -1), "height", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), np.zeros(3), 24.0), "height", TypeError),
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), use_cues=3), "use_cues", TypeError),
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), init=0), "init", TypeError),
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), seed=-1), "seed", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), max_iter=2.0), "max_iter", TypeError),
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), tol="1e-3"), "tol", TypeError),
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), truncation=1), "truncation", TypeError),
    (lambda: travrs.fit_generative_model(CUES, np.ones(3), prior=np.full(3, 0.5), obstacle_rate=1), "obstacle_rate", TypeError),
    (lambda: travrs.generative_log_ratio(CUES, np.ones((2, 2)), np.ones(2), np.zeros(3), 24, lam="x"), "lam", TypeError),
    (lambda: travrs.paint_superpixels(LABELS, np.zeros(1), fill="x"), "fill", TypeError),
    (lambda: travrs.set_num_threads(-1), "n", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: travrs.Camera(np.eye(3), 32.0, 24), "width", TypeError),
    (lambda: travrs.Camera(np.eye(3), 32, "24"), "height", TypeError),
    (lambda: travrs.Camera(np.eye(3), 32, 24, model=0), "model", TypeError),
    (lambda: CAM.rescaled(16, 12.5), "height", TypeError),
    (lambda: travrs.project_footprint(CAM, T, PATH, "0.5"), "width", TypeError),
    (lambda: travrs.visible_fraction(CAM, T, PATH, 0.5, None), "length", TypeError),
    (lambda: travrs.footprint_sample_points(PATH, 0.5, sample_spacing="0.1"), "sample_spacing", TypeError),
    (lambda: travrs.footprint_polygons(PATH, 0.5, length=[1]), "length", TypeError),
    (lambda: travrs.patch_coverage(np.zeros((4, 4), bool), (2,)), "grid_shape", ValueError),
    (lambda: travrs.patch_mask(np.zeros((4, 4), bool), (2, 2), threshold="half"), "threshold", TypeError),
    (lambda: travrs.check_rigid_transform(T, name=3), "name", TypeError),
    # A bool is an int to Python but not a count: travrs._args refuses it, and
    # the Rust functions took True as 1.
    (lambda: travrs.slic(IMG, True), "n_segments", TypeError),
    (lambda: travrs.felzenszwalb(IMG, min_size=False), "min_size", TypeError),
    (lambda: travrs.Camera(np.eye(3), True, 24), "width", TypeError),
    (lambda: travrs.set_num_threads(True), "n", TypeError),
    # The TARTS kernels of _core (travrs.prototype checks first, but they are importable).
    (lambda: travrs._core.match_superpixels(LABELS, FEATURES, PROTOS, alignment=None), "alignment", TypeError),
    (lambda: travrs._core.match_superpixels(LABELS, FEATURES, PROTOS, threshold=0.5), "threshold", TypeError),
    (lambda: travrs._core.superpixel_features(LABELS, FEATURES, eta="x"), "eta", TypeError),
    (lambda: travrs._core.segment_frame(IMG, FEATURES, PROTOS, 2.0), "n_segments", TypeError),
    (lambda: travrs._core.reference_prototypes([FEATURES], -1), "n_prototypes", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: travrs._core.reference_prototypes([FEATURES], 1, True), "max_iter", TypeError),
    (lambda: travrs._core.handcrafted_features(IMG, -1, 2), "rows", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: travrs._core.handcrafted_features(IMG, 2, 2.0), "cols", TypeError),
    (lambda: travrs._core.handcrafted_features(IMG, 2, 2, standardise=1), "standardise", TypeError),
    # The engine of travrs.GenerativeSegmenter (which checks first, but it is importable).
    (lambda: GP(cues="hue"), "cues", TypeError),
    (lambda: GP(safe_window=(0, 0, 4)), "safe_window", ValueError),
    (lambda: GP(floor="x"), "floor", TypeError),
    (lambda: GP(max_iter=True), "max_iter", TypeError),
    (lambda: GP(max_iter=-1), "max_iter", ValueError),  # out of range: ValueError, not Python's OverflowError
    (lambda: GP(tol=None), "tol", TypeError),
    (lambda: GP(truncation=1), "truncation", TypeError),
    (lambda: GP(obstacle_rate=None), "obstacle_rate", TypeError),
    (lambda: GP(init=0), "init", TypeError),
    (lambda: GP(seed=-1), "seed", ValueError),
    (lambda: GP(temporal="yes"), "temporal", TypeError),
    (lambda: GP(temporal_steps=True), "temporal_steps", TypeError),
    (lambda: GP(superpixels=None), "superpixels", TypeError),
    (lambda: GP(sigma="0.5"), "sigma", TypeError),
    (lambda: GP(k=[1]), "k", TypeError),
    (lambda: GP(min_size=False), "min_size", TypeError),
    (lambda: GP(min_size=-1), "min_size", ValueError),
    (lambda: GP(grey=1), "grey", TypeError),
]


@pytest.mark.parametrize("call, name, error", CASES, ids=[f"{i}-{c[1]}" for i, c in enumerate(CASES)])
def test_conversion_error_names_the_argument(call, name, error):
    with pytest.raises(error) as info:
        call()
    assert re.match(rf"{name}: \S", str(info.value)), str(info.value)


def test_text_signatures_show_the_defaults():
    """The functions whose string defaults are built in Rust state them in
    their text signature, as Python would."""
    p = inspect.signature(travrs.slic).parameters
    assert (p["n_segments"].default, p["distance"].default, p["merge"].default) == (400, "euclidean", "earlier")
    p = inspect.signature(travrs.fit_generative_model).parameters
    assert (p["init"].default, p["truncation"].default, p["obstacle_rate"].default, p["tol"].default) == (
        "fixed", "mle", "free", 1e-3)
    assert inspect.signature(travrs.check_rigid_transform).parameters["name"].default == "T"
    if sys.version_info >= (3, 10):  # a class's text signature needs 3.10 under the stable ABI
        assert inspect.signature(travrs._core.Camera).parameters["model"].default == "pinhole"
        p = inspect.signature(GP).parameters
        assert (p["truncation"].default, p["init"].default, p["superpixels"].default, p["min_size"].default) == (
            "mle", "fixed", "felzenszwalb", 100)


def test_the_defaults_are_the_text_signatures():
    """Called with its defaults, slic gives what the stated defaults give."""
    img = np.random.default_rng(0).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    kw = {k: v.default for k, v in inspect.signature(travrs.slic).parameters.items() if k != "image"}
    np.testing.assert_array_equal(travrs.slic(img), travrs.slic(img, **kw))
