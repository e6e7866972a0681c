"""travrs.recording: the rerun recording's time timeline follows what the
stamps count (python/travrs/recording.py)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from travrs.recording import RerunRecording


def _frame(stamp):
    return SimpleNamespace(index=0, image=np.zeros((6, 8, 3), np.uint8), stamp=stamp, pose=None, camera=None)


def _result():
    return SimpleNamespace(mask=np.zeros((6, 8), bool), probability=np.zeros((6, 8), np.float32))


@pytest.mark.parametrize("clock, kind", [("relative", "duration"), ("epoch", "timestamp")])
def test_the_time_timeline_is_a_duration_or_a_date(tmp_path, monkeypatch, clock, kind):
    """A video's ``index / fps`` is a duration; a bag's header stamp (seconds
    since the Unix epoch) a date and time."""
    rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    calls = []
    real = rr.RecordingStream.set_time

    def spy(self, timeline, **kw):
        calls.append((timeline, kw))
        return real(self, timeline, **kw)

    monkeypatch.setattr(rr.RecordingStream, "set_time", spy)
    with RerunRecording(tmp_path / "r.rrd", clock=clock) as rec:
        rec.log_frame(_frame(1.7e9 + 0.25), _result(), "generative")
    assert ("time", {kind: 1.7e9 + 0.25}) in calls
    assert (tmp_path / "r.rrd").read_bytes()[:3] == b"RRF"


def test_a_frame_without_a_stamp_has_no_time(tmp_path, monkeypatch):
    rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    calls = []
    monkeypatch.setattr(rr.RecordingStream, "set_time", lambda self, timeline, **kw: calls.append(timeline))
    with RerunRecording(tmp_path / "r.rrd", clock="epoch") as rec:
        rec.log_frame(_frame(None), _result(), "generative")
    assert calls == ["frame"]


def test_an_unknown_clock_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="clock: expected one of"):
        RerunRecording(tmp_path / "r.rrd", clock="gps")
    assert list(tmp_path.iterdir()) == []
