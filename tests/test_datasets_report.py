"""Argument checks of travrs.datasets and travrs.report."""

from __future__ import annotations

import numpy as np
import pytest

from travrs import datasets, report


def test_ignore_takes_any_integer_sequence():
    lab = np.array([[0, 5, 2]])
    for ign in ([0], (0,), np.array([0]), np.array([0], np.uint8), range(1)):
        pos, valid = datasets.ground_truth(lab, "binary", ignore=ign)
        assert valid.tolist() == [[False, True, True]] and pos.tolist() == [[False, True, True]]
    assert datasets.get_protocol("binary", np.array([0, 2])).ignore == (0, 2)
    assert datasets.get_protocol("ycor-trail", [7]).ignore == (0, 2, 7)
    for none in (None, [], (), np.array([], np.int64)):
        assert datasets.get_protocol("binary", none).ignore == ()


@pytest.mark.parametrize("bad", ["12", 5, np.int64(5), np.array(0), [1.7], [1.0], np.array([1.0]), [True], [[1]]])
def test_ignore_rejects_strings_scalars_non_integers(bad):
    with pytest.raises(TypeError, match="ignore"):
        datasets.get_protocol("binary", bad)


def test_protocol_must_be_a_name():
    with pytest.raises(TypeError, match="protocol"):
        datasets.get_protocol(["binary"])


def test_find_pairs_checks_suffixes(tmp_path):
    (tmp_path / "a.png").write_bytes(b"")
    (tmp_path / "a_gt.png").write_bytes(b"")
    assert datasets.find_pairs(tmp_path, ["_gt"]) == [(tmp_path / "a.png", tmp_path / "a_gt.png")]
    with pytest.raises(TypeError, match="suffixes"):
        datasets.find_pairs(tmp_path, "_gt")
    with pytest.raises(ValueError, match="suffixes"):
        datasets.find_pairs(tmp_path, [""])


@pytest.mark.parametrize("size, err", [((0, 0), ValueError), ((8, -1), ValueError), ((8.0, 6), TypeError), (8, TypeError)])
def test_load_labelled_checks_size(tmp_path, size, err):
    with pytest.raises(err, match="size"):
        next(datasets.load_labelled(tmp_path, "static", size=size))


def test_numpy_scalars_format_like_python_ones(tmp_path):
    t = report.format_table(["a", "b", "c", "d"],
                            [[np.float32("nan"), np.float32(0.123456), np.float16(2.5), np.int32(7)]])
    assert t == report.format_table(["a", "b", "c", "d"], [[float("nan"), 0.123456, 2.5, 7]])
    assert t.splitlines()[2] == "| – | 0.123 | 2.5 | 7 |"
    p = report.write_csv(tmp_path / "o.csv", ["a", "b", "c"], [[np.float32("nan"), np.float64("inf"), np.float32(0.5)]])
    assert p.read_text() == "a,b,c\n,,0.5\n"


def test_rows_need_one_cell_per_header(tmp_path):
    with pytest.raises(ValueError, match=r"rows\[0\]: expected 2 cells"):
        report.format_table(["a", "b"], [[1]])
    with pytest.raises(ValueError, match=r"rows\[1\]: expected 1 cells"):
        report.format_table(["a"], [[1], [1, 2]])
    with pytest.raises(ValueError, match=r"rows\[0\]"):
        report.write_csv(tmp_path / "o.csv", ["a"], [[1, 2]])
    assert not (tmp_path / "o.csv").exists()
    assert report.format_table(["a"], ([i] for i in range(2))).splitlines()[3] == "| 1 |"
