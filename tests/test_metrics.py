"""Evaluation measures against hand-worked cases."""

from __future__ import annotations

import numpy as np
import pytest

from travrs import metrics
from travrs.datasets import ground_truth


def test_binary_scores_hand_worked():
    pred = np.array([[1, 1, 0], [0, 1, 0]], bool)
    gt = np.array([[1, 0, 0], [1, 1, 0]], bool)
    s = metrics.binary_scores(pred, gt)
    assert (s.tp, s.fp, s.fn, s.tn) == (2, 1, 1, 2)
    assert s.precision == pytest.approx(2 / 3)
    assert s.recall == pytest.approx(2 / 3)
    assert s.f_score == pytest.approx(2 / 3)
    assert s.iou == pytest.approx(2 / 4)
    assert s.accuracy == pytest.approx(4 / 6)


def test_binary_scores_ignores_invalid_pixels():
    pred = np.array([1, 1, 0, 0], bool)
    gt = np.array([1, 0, 0, 1], bool)
    valid = np.array([1, 0, 1, 0], bool)
    s = metrics.binary_scores(pred, gt, valid)
    assert (s.tp, s.fp, s.fn, s.tn) == (1, 0, 0, 1)


def test_degenerate_scores_are_defined():
    empty = np.zeros((2, 2), bool)
    s = metrics.binary_scores(empty, empty)
    assert (s.precision, s.recall, s.iou, s.accuracy) == (1.0, 1.0, 1.0, 1.0)
    s = metrics.binary_scores(empty, ~empty)
    assert s.precision == 0.0 and s.recall == 0.0 and s.f_score == 0.0


def test_summarize_mean_std_pooled():
    a = metrics.Scores(1, 0, 1, 2)  # accuracy 0.75
    b = metrics.Scores(0, 0, 0, 4)  # accuracy 1.0
    out = metrics.summarize([a, b])
    assert out["accuracy"]["mean"] == pytest.approx(0.875)
    assert out["accuracy"]["std"] == pytest.approx(0.125)
    assert out["accuracy"]["pooled"] == pytest.approx(7 / 8)


def test_boundary_recall_hand_worked():
    gt = np.zeros((6, 6), int)
    gt[:, 3:] = 1  # boundary pixels: column 2
    sp = np.zeros((6, 6), int)
    sp[:, 5:] = 1  # boundary at column 4: 2 px away
    assert metrics.boundary_recall(sp, gt, tolerance=2) == 1.0
    assert metrics.boundary_recall(sp, gt, tolerance=1) == 0.0
    sp[:3, :3] = 2  # the top half now has a boundary at column 2 (rows 0..2)
    sp[:3, 3:] = 3
    assert metrics.boundary_recall(sp, gt, tolerance=0) == pytest.approx(0.5)


def test_undersegmentation_error_hand_worked():
    gt = np.array([[0, 0, 1, 1]])
    assert metrics.undersegmentation_error(np.array([[0, 0, 1, 1]]), gt) == 0.0
    # one superpixel straddling both segments 3:1 -> leaks 1 px into each count
    sp = np.array([[0, 0, 0, 1]])
    # superpixel 0 ∩ g0 = 2 (outside 1), ∩ g1 = 1 (outside 2) -> min 1 + min 1; sp 1 inside g1 -> 0
    assert metrics.undersegmentation_error(sp, gt) == pytest.approx(2 / 4)


def test_adjusted_rand_index_known_values():
    a = np.array([0, 0, 1, 1])
    assert metrics.adjusted_rand_index(a, np.array([5, 5, 7, 7])) == pytest.approx(1.0)
    # Classic example: ARI([0,0,1,1],[0,0,1,2]) = 0.5714285714 (sklearn)
    assert metrics.adjusted_rand_index(a, np.array([0, 0, 1, 2])) == pytest.approx(4 / 7)
    # ARI([0,0,0,1,1,1],[0,0,1,1,2,2]) = 0.2424242424 (sklearn)
    assert metrics.adjusted_rand_index(np.array([0, 0, 0, 1, 1, 1]), np.array([0, 0, 1, 1, 2, 2])) == pytest.approx(
        0.24242424242
    )


def test_connected_segments_split_same_class():
    c = np.array([[1, 0, 1]])
    seg = metrics.connected_segments(c)
    assert len(np.unique(seg)) == 3


@pytest.mark.parametrize("connectivity", [4, 8])
def test_connected_segments_match_scipy_labelling(connectivity):
    """The segments are the connected regions of each class, as
    scipy.ndimage.label finds them (the same partition), numbered from 0."""
    ndi = pytest.importorskip("scipy.ndimage")
    rng = np.random.default_rng(7)
    structure = ndi.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    for shape in [(1, 1), (7, 1), (31, 45), (120, 160)]:
        classes = rng.integers(0, 3, shape)
        seg = metrics.connected_segments(classes, connectivity)
        ref = np.zeros(shape, np.int64)
        for v in np.unique(classes):
            lab, _ = ndi.label(classes == v, structure=structure)
            ref[classes == v] = lab[classes == v] + ref.max()
        assert seg.dtype == np.int32 and seg.min() == 0 and seg.max() + 1 == len(np.unique(ref))
        # the same partition: each segment is one reference region and back
        pairs = np.unique(np.stack([seg.ravel(), ref.ravel()]), axis=1)
        assert pairs.shape[1] == len(np.unique(seg)) == len(np.unique(ref))


def test_protocols():
    lab = np.array([[0, 1, 2, 3, 5]])
    pos, valid = ground_truth(lab, "ycor-trail")
    assert pos.tolist() == [[False, True, False, True, False]]
    assert valid.tolist() == [[False, True, False, True, True]]
    pos, valid = ground_truth(np.array([[0, 255, 128, 100]]), "static")
    assert pos.tolist() == [[False, True, True, False]] and valid.all()
    with pytest.raises(ValueError, match="protocol"):
        ground_truth(lab, "nope")


def test_label_metrics_reject_nan_labels():
    # NaN differs from itself: a boundary everywhere, one region or one per pixel.
    lab = np.array([[0.0, 1.0], [np.nan, 1.0]])
    ok = np.array([[0, 1], [0, 1]])
    for call, name in [(lambda: metrics.boundary_map(lab), "labels"), (lambda: metrics.boundary_recall(lab, ok), "labels"),
                       (lambda: metrics.boundary_recall(ok, lab), "ground_truth"),
                       (lambda: metrics.adjusted_rand_index(ok, lab), "b"),
                       (lambda: metrics.undersegmentation_error(lab, ok), "labels")]:
        with pytest.raises(ValueError, match=rf"^{name}: holds NaN values"):
            call()
    assert metrics.adjusted_rand_index(ok.astype(float), ok) == 1.0  # float labels without NaN still count


def test_connected_segments_rejects_nan_and_bad_connectivity():
    with pytest.raises(ValueError, match="classes.*NaN"):
        metrics.connected_segments(np.array([[np.nan, 1.0]]))
    for bad, err in ((6, ValueError), (4.0, TypeError), ("8", TypeError), (True, TypeError)):
        with pytest.raises(err, match="connectivity"):
            metrics.connected_segments(np.eye(3), connectivity=bad)
    # the two diagonal 1s: 2 segments of class 1 with 4-connectivity, 1 with 8
    eye = np.eye(2)
    assert len(np.unique(metrics.connected_segments(eye, connectivity=4))) == 4
    assert len(np.unique(metrics.connected_segments(eye, connectivity=8))) == 2


def test_adjusted_rand_index_needs_same_shape():
    a = np.array([[0, 0, 1], [1, 2, 2]])
    with pytest.raises(ValueError, match=r"a: expected shape \(3, 2\) \(the same as b's\), got \(2, 3\)"):
        metrics.adjusted_rand_index(a, a.T.copy())
    with pytest.raises(ValueError, match="a, b: expected non-empty"):
        metrics.adjusted_rand_index(np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="labels, ground_truth: expected non-empty"):
        metrics.undersegmentation_error(np.zeros((0, 0)), np.zeros((0, 0)))
    with pytest.raises(ValueError, match="labels: expected shape"):
        metrics.undersegmentation_error(np.zeros((2, 3)), np.zeros((3, 2)))


def test_binary_scores_rejects_non_bool_masks():
    gt = np.zeros((2, 2), bool)
    with pytest.raises(TypeError, match="pred: .*float64.*threshold"):
        metrics.binary_scores(np.full((2, 2), np.nan), gt)
    with pytest.raises(TypeError, match="pred"):
        metrics.binary_scores(np.array([[0.2, 0.0], [0.0, 0.0]]), gt)
    with pytest.raises(TypeError, match="positive: .*several non-zero values"):
        metrics.binary_scores(gt, np.array([[0, 1], [2, 255]], np.uint8))  # class labels, not a mask
    with pytest.raises(TypeError, match="valid"):
        metrics.binary_scores(gt, gt, np.full((2, 2), 0.5))
    # 0/1 and 0/255 mask images are masks: the same counts as the bool form
    pred = np.array([[1, 1, 0], [0, 1, 0]], np.uint8)
    truth = np.array([[1, 0, 0], [1, 1, 0]])
    want = metrics.binary_scores(pred.astype(bool), truth.astype(bool))
    assert metrics.binary_scores(pred, truth) == want
    assert metrics.binary_scores(pred * 255, truth * 255) == want


def test_boundary_recall_checks_tolerance_and_dims():
    gt = np.zeros((6, 6), int)
    gt[:, 3:] = 1
    sp = np.zeros((6, 6), int)
    sp[:, 5:] = 1
    for bad, err in ((float("nan"), TypeError), (float("inf"), TypeError), ("2", TypeError),
                     (None, TypeError), (1.7, TypeError), (-1, ValueError)):
        with pytest.raises(err, match="tolerance"):
            metrics.boundary_recall(sp, gt, tolerance=bad)
    # a tolerance past the image reaches every pixel, as does the larger side
    assert metrics.boundary_recall(sp, gt, tolerance=10**6) == 1.0
    assert metrics.boundary_recall(sp, gt, tolerance=np.int64(2)) == 1.0
    with pytest.raises(ValueError, match="labels: expected a 2-D"):
        metrics.boundary_recall(np.array([0, 1]), np.array([0, 1]))
    with pytest.raises(ValueError, match="ground_truth: expected a 2-D"):
        metrics.boundary_recall(np.zeros((3, 3)), np.arange(27).reshape(3, 3, 3))
    with pytest.raises(ValueError, match="labels: expected a 2-D"):
        metrics.boundary_map(np.zeros((3, 3, 3)))


def test_summarize_rejects_non_scores():
    with pytest.raises(TypeError, match=r"scores\[0\]: expected a Scores"):
        metrics.summarize([1, 2])
    with pytest.raises(TypeError, match="scores: expected a sequence of Scores"):
        metrics.summarize(5)
