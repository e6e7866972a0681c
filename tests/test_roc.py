"""travrs.metrics.roc_curve against a brute-force threshold sweep and the
rank (Mann–Whitney) form of the AUC."""

from __future__ import annotations

import numpy as np
import pytest

from travrs import metrics


def brute_force(scores, positive):
    """Every distinct score as a threshold, highest first; rates counted directly."""
    ts = np.unique(scores)[::-1]
    tpr = [0.0] + [float(((scores >= t) & positive).sum() / positive.sum()) for t in ts]
    fpr = [0.0] + [float(((scores >= t) & ~positive).sum() / (~positive).sum()) for t in ts]
    return ts, np.array(tpr), np.array(fpr)


def rank_auc(scores, positive):
    sp, sn = scores[positive], scores[~positive]
    d = sp[:, None] - sn[None, :]
    return float(((d > 0).sum() + 0.5 * (d == 0).sum()) / d.size)


def test_matches_the_brute_force_sweep_with_ties(rng):
    s = rng.integers(0, 12, (20, 15)).astype(np.float64)  # many ties
    p = rng.random((20, 15)) < 0.4 + 0.04 * s
    c = metrics.roc_curve(s, p)
    ts, tpr, fpr = brute_force(s.ravel(), p.ravel())
    np.testing.assert_array_equal(c.thresholds, ts)
    np.testing.assert_allclose(c.tpr, tpr)
    np.testing.assert_allclose(c.fpr, fpr)
    assert c.auc == pytest.approx(rank_auc(s.ravel(), p.ravel()), abs=1e-12)
    assert c.tpr[-1] == 1.0 and c.fpr[-1] == 1.0
    assert (c.positives, c.negatives) == (int(p.sum()), int((~p).sum()))


def test_pools_images_and_respects_valid(rng):
    s1, s2 = rng.normal(size=(8, 8)), rng.normal(size=(5, 7))
    p1, p2 = s1 + rng.normal(size=s1.shape) > 0, s2 + rng.normal(size=s2.shape) > 0
    v1 = rng.random(s1.shape) < 0.7
    c = metrics.roc_curve([s1, s2], [p1, p2], [v1, np.ones(s2.shape, bool)])
    s = np.r_[s1[v1], s2.ravel()]
    p = np.r_[p1[v1], p2.ravel()]
    assert c.auc == pytest.approx(rank_auc(s, p), abs=1e-12)
    fx, ty = c.at(0.0)
    assert ty == pytest.approx(((s >= 0) & p).sum() / p.sum())
    assert fx == pytest.approx(((s >= 0) & ~p).sum() / (~p).sum())


def test_perfect_and_inverted_scores():
    p = np.array([True, True, False, False])
    assert metrics.roc_curve(np.array([3.0, 2.0, 1.0, 0.0]), p).auc == 1.0
    assert metrics.roc_curve(np.array([0.0, 1.0, 2.0, 3.0]), p).auc == 0.0
    assert metrics.roc_curve(np.zeros(4), p).auc == 0.5


@pytest.mark.parametrize("scores, positive, msg", [
    (np.zeros(4), np.ones(4, bool), "both classes"),
    (np.zeros(4), np.zeros(4, bool), "both classes"),
    (np.array([0.0, np.nan, 1.0, 2.0]), np.array([True, False, True, False]), "NaN"),
    (np.zeros(3), np.zeros(4, bool), "shape"),
])
def test_bad_input(scores, positive, msg):
    with pytest.raises(ValueError, match=msg):
        metrics.roc_curve(scores, positive)


def test_at_checks_threshold():
    c = metrics.roc_curve(np.array([0.1, 0.9]), np.array([False, True]))
    with pytest.raises(ValueError, match="threshold"):
        c.at(float("nan"))
    for bad in ("0.5", None, True):
        with pytest.raises(TypeError, match="threshold"):
            c.at(bad)
    # inf: nothing predicted; -inf: everything; in between: the brute-force rates
    assert c.at(float("inf")) == (0.0, 0.0)
    assert c.at(-float("inf")) == (1.0, 1.0)
    assert c.at(0.5) == (0.0, 1.0) and c.at(0.9) == (0.0, 1.0) and c.at(np.float64(0.1)) == (1.0, 1.0)
    assert c.at(np.float32(0.5)) == (0.0, 1.0) and c.at(0) == (1.0, 1.0)


def test_rejects_non_bool_masks_and_non_real_scores():
    s = np.array([0.1, 0.9])
    with pytest.raises(TypeError, match=r"positive\[0\]"):
        metrics.roc_curve(s, np.array([0.0, 0.7]))
    with pytest.raises(TypeError, match=r"valid\[0\]"):
        metrics.roc_curve(s, np.array([False, True]), np.array([1.0, np.nan]))
    with pytest.raises(TypeError, match=r"scores\[0\]"):
        metrics.roc_curve(np.array(["a", "b"]), np.array([False, True]))
    # 0/1 integer masks give the bool masks' curve
    c = metrics.roc_curve(s, np.array([0, 1]))
    assert c.auc == 1.0


def test_integer_scores_are_exact_beyond_2_53():
    big = 2**53
    s = np.array([big, big + 1, big + 2, big + 1], np.int64)  # float64 would merge big and big+1
    p = np.array([False, True, True, False])
    c = metrics.roc_curve(s, p)
    ts, tpr, fpr = brute_force(s, p)
    np.testing.assert_array_equal(c.thresholds, ts)
    np.testing.assert_allclose(c.tpr, tpr)
    np.testing.assert_allclose(c.fpr, fpr)
    assert c.auc == pytest.approx(rank_auc(s, p))  # 0.875
    assert c.at(big + 1) == (0.5, 1.0)
    u = metrics.roc_curve(np.array([3, 1, 2], np.uint8), np.array([True, False, True]))
    assert list(u.thresholds) == [3, 2, 1] and u.auc == 1.0


def test_int64_and_uint64_maps_pool_exactly():
    # NumPy concatenates int64 with uint64 as float64, merging 2**62 + 1 with 2**62.
    pos = [np.array([2**62 + 1], np.int64), np.array([2**63 + 1], np.uint64)]
    neg = [np.array([2**62], np.int64), np.array([2**63], np.uint64)]
    s = [np.r_[pos[0], neg[0]], np.r_[pos[1], neg[1]]]
    p = [np.array([True, False])] * 2
    c = metrics.roc_curve(s, p)
    assert c.thresholds.dtype == np.uint64 and c.auc == 0.75  # Mann–Whitney: 3 of 4 pairs ordered
    small = metrics.roc_curve([np.array([5, -1], np.int64), np.array([7, 2], np.uint64)], p)
    assert small.thresholds.dtype == np.int64 and list(small.thresholds) == [7, 5, 2, -1]
    with pytest.raises(ValueError, match="fit no one integer type"):
        metrics.roc_curve([np.array([-1, 0], np.int64), np.array([2**63, 0], np.uint64)], p)
