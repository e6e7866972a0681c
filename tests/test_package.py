"""The installed package: import, version, thread control."""

from __future__ import annotations

import travrs


def test_version_is_a_string():
    assert isinstance(travrs.__version__, str) and travrs.__version__.count(".") == 2


def test_set_num_threads_round_trip():
    try:
        travrs.set_num_threads(1)
        assert travrs.get_num_threads() == 1
        travrs.set_num_threads(2)
        assert travrs.get_num_threads() == 2
    finally:
        travrs.set_num_threads(0)
    assert travrs.get_num_threads() >= 1
