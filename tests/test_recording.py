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


def _posed_frame(i, x, y=0.0, yaw=0.0):
    from travrs import Camera

    cam = Camera(np.array([[8.0, 0, 4], [0, 8.0, 3], [0, 0, 1]]), 8, 6)
    return SimpleNamespace(index=i, image=np.zeros((6, 8, 3), np.uint8), stamp=None,
                           pose=np.array([x, y, yaw]), camera=cam)


def _strips_spy(monkeypatch, rr):
    strips = []
    real = rr.LineStrips3D

    def spy(s, **kw):
        strips.append([np.asarray(p, np.float64) for p in s])
        return real(s, **kw)

    monkeypatch.setattr(rr, "LineStrips3D", spy)
    return strips


def test_the_footprint_drawn_is_the_one_of_the_adapters_path(tmp_path, monkeypatch):
    """The footprint is drawn around the poses the update used (the adapter
    thins a long path), not around the last frames' poses."""
    rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    from travrs import AdapterUpdate, _core

    strips = _strips_spy(monkeypatch, rr)
    T = np.eye(4)
    T[2, 3] = 0.5
    path = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [4.0, 1.0, 0.5]])  # thinned: not the frames' poses
    event = SimpleNamespace(update=AdapterUpdate(5, None, True, "", path_poses=3), past_image=None,
                            footprint=None, width=0.6, length=0.2, path=path)
    with RerunRecording(tmp_path / "r.rrd") as rec:
        for i in range(5):
            rec.log_frame(_posed_frame(i, 0.001 * i), _result(), "generative", T_base_camera=T)
        rec.log_frame(_posed_frame(5, 4.0, 1.0, 0.5), _result(), "generative", event, T_base_camera=T)
    want = _core.footprint_polygons(path, 0.6, 0.2)
    footprint = strips[0]
    assert len(footprint) == len(want)
    for got, poly in zip(footprint, want):  # closed, on the ground
        np.testing.assert_allclose(got, np.c_[np.r_[poly, poly[:1]], np.zeros(len(poly) + 1)])


def test_the_robots_path_keeps_positions_a_centimetre_apart(tmp_path, monkeypatch):
    rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    strips = _strips_spy(monkeypatch, rr)
    T = np.eye(4)
    xs = [0.0] * 50 + [0.004, 0.012, 0.0125, 0.03]  # standing still, then creeping forward
    with RerunRecording(tmp_path / "r.rrd") as rec:
        for i, x in enumerate(xs):
            rec.log_frame(_posed_frame(i, x), _result(), "generative", T_base_camera=T)
    (path,) = strips[-1]
    np.testing.assert_allclose(path, [[0.0, 0, 0], [0.012, 0, 0], [0.03, 0, 0]])
