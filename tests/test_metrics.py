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


def test_protocols():
    lab = np.array([[0, 1, 2, 3, 5]])
    pos, valid = ground_truth(lab, "ycor-trail")
    assert pos.tolist() == [[False, True, False, True, False]]
    assert valid.tolist() == [[False, True, False, True, True]]
    pos, valid = ground_truth(np.array([[0, 255, 128, 100]]), "static")
    assert pos.tolist() == [[False, True, True, False]] and valid.all()
    with pytest.raises(ValueError, match="protocol"):
        ground_truth(lab, "nope")
