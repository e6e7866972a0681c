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


def test_three_significant_digits_never_turn_scientific_at_1000():
    # 999.5 rounded to 3 digits is 1000, which '.3g' wrote as 1e+03.
    t = report.format_table(["ms"], [[999.4], [999.5], [999.9], [1000.0], [-999.7], [12345.6], [0.000123]])
    assert [r.strip("| ") for r in t.splitlines()[2:]] == ["999", "1000", "1000", "1000", "-1000", "12346", "0.000123"]


def test_rows_need_one_cell_per_header(tmp_path):
    with pytest.raises(ValueError, match=r"rows\[0\]: expected 2 cells"):
        report.format_table(["a", "b"], [[1]])
    with pytest.raises(ValueError, match=r"rows\[1\]: expected 1 cells"):
        report.format_table(["a"], [[1], [1, 2]])
    with pytest.raises(ValueError, match=r"rows\[0\]"):
        report.write_csv(tmp_path / "o.csv", ["a"], [[1, 2]])
    assert not (tmp_path / "o.csv").exists()
    assert report.format_table(["a"], ([i] for i in range(2))).splitlines()[3] == "| 1 |"


def test_a_csv_written_row_by_row_is_the_one_written_at_once(tmp_path):
    rows = [[1, "a b", np.float32("nan")], [np.int64(2), 'quote "x"', 0.25], [3, "", np.float64("inf")]]
    whole = report.write_csv(tmp_path / "whole.csv", ["i", "s", "v"], rows)
    with report.CsvRowWriter(tmp_path / "rows.csv", ["i", "s", "v"]) as w:
        for r in rows:
            w.write(r)
        # Each row is on disk as it is written, under a temporary name.
        (part,) = [p for p in tmp_path.iterdir() if p.name.startswith(".rows.csv.")]
        assert part.read_text().count("\n") == 1 + len(rows) and not (tmp_path / "rows.csv").exists()
    assert (tmp_path / "rows.csv").read_bytes() == whole.read_bytes() and w.rows == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rows.csv", "whole.csv"]


def test_a_csv_written_row_by_row_is_not_left_half_written(tmp_path):
    with pytest.raises(RuntimeError):
        with report.CsvRowWriter(tmp_path / "t.csv", ["a"]) as w:
            w.write([1])
            raise RuntimeError("the run failed")
    w = report.CsvRowWriter(tmp_path / "u.csv", ["a", "b"])
    with pytest.raises(ValueError, match=r"rows\[0\]: expected 2 cells"):
        w.write([1])
    w.close(ok=False)
    assert list(tmp_path.iterdir()) == []


def test_resized_labels_stay_on_the_area_resized_image():
    """Labels resized with cv2.INTER_NEAREST sat about half an output pixel
    down and right of the INTER_AREA image. The reference is the centroid of
    each rectangle's indicator resized by area, which is where the image
    shows it."""
    import cv2

    rng = np.random.default_rng(11)
    H, W, h, w = 544, 1024, 120, 160
    offsets, nearest = [], []
    for _ in range(300):
        y0, x0 = rng.integers(0, H - 80), rng.integers(0, W - 120)
        y1, x1 = y0 + rng.integers(30, 80), x0 + rng.integers(40, 120)
        lab = np.zeros((H, W), np.int32)
        lab[y0:y1, x0:x1] = 1
        got = datasets.resize_labels(lab, (w, h))
        assert got.shape == (h, w) and got.dtype == np.int32
        area = cv2.resize(lab.astype(np.float64), (w, h), interpolation=cv2.INTER_AREA)
        yy, xx = np.mgrid[0:h, 0:w]
        c_area = np.array([(area * yy).sum(), (area * xx).sum()]) / area.sum()
        c_got = np.array([yy[got == 1].mean(), xx[got == 1].mean()])
        offsets.append(c_got - c_area)
        old = cv2.resize(lab, (w, h), interpolation=cv2.INTER_NEAREST)
        nearest.append(np.array([yy[old == 1].mean(), xx[old == 1].mean()]) - c_area)
    mean = np.abs(np.mean(offsets, axis=0))
    assert np.all(mean < 0.1), mean  # the rounding of 300 rectangles' edges averages out
    assert np.all(np.mean(nearest, axis=0) > 0.4), np.mean(nearest, axis=0)  # what INTER_NEAREST did
    np.testing.assert_array_equal(datasets.resize_labels(np.arange(12).reshape(3, 4), (4, 3)), np.arange(12).reshape(3, 4))
    for bad, err in [((2.5, 2), TypeError), ((0, 2), ValueError), ((True, 2), TypeError), ((3,), TypeError)]:
        with pytest.raises(err, match="size"):
            datasets.resize_labels(np.zeros((4, 4), np.int32), bad)
    for bad in [np.zeros(5, np.int32), np.zeros((0, 3), np.int32), np.zeros((2, 2), np.float32)]:
        with pytest.raises(ValueError, match="labels: expected a non-empty 2-D integer label map"):
            datasets.resize_labels(bad, (2, 2))
