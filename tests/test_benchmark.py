"""travrs.benchmark's timing helpers, on a fake clock: which calls they make,
in which order, and which they time (python/travrs/benchmark.py)."""

from __future__ import annotations

import pytest

from travrs import benchmark


@pytest.fixture
def clock(monkeypatch):
    """A clock that only the functions under test advance, by their cost."""
    state = {"now": 0.0, "calls": []}
    monkeypatch.setattr(benchmark.time, "perf_counter", lambda: state["now"])

    def fn(name, cost):
        def call():
            state["calls"].append(name)
            state["now"] += cost
        return call

    state["fn"] = fn
    return state


def test_blocked_times_calls_each_function_in_blocks_and_skips_the_first_call(clock):
    n = {"a": 0}

    def a():  # the first call of each block is the expensive one: it must not be timed
        n["a"] += 1
        clock["calls"].append("a")
        clock["now"] += 100.0 if (n["a"] - 1) % 4 == 0 else 1.0

    times = benchmark.blocked_times([a, clock["fn"]("b", 3.0)], block=3, rounds=2)
    assert clock["calls"] == (["a"] * 4 + ["b"] * 4) * 2
    assert times == [1.0, 3.0]


def test_interleaved_times_alternates_every_call(clock):
    times = benchmark.interleaved_times([clock["fn"]("a", 2.0), clock["fn"]("b", 5.0)], repeat=3, warmup=1)
    assert clock["calls"] == ["a", "b"] * 4
    assert times == [2.0, 5.0]
