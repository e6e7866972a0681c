"""The ``travrs`` command line: every command through its entry point
(``travrs.cli.main``) and once through the installed console script, on small
generated inputs; the files each writes and what it prints; exit codes 0 / 1
/ 2 and bad input (nothing written). The expected values are recomputed
here independently: the segmenters called directly, confusion counts by
hand, AUC by pairwise comparison."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest

import travrs
from travrs import cli, io, synth
from video_helpers import placed_frames, read_video, timing_stamps

W, H = 128, 96


def run(argv, capsys):
    rc = cli.main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def no_partial_files(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if ".part" in p.name]


@pytest.fixture(scope="module")
def frames():
    seq = synth.default_sequence(24, width=W, height=H)
    return seq, list(seq)


@pytest.fixture(scope="module")
def images(tmp_path_factory, frames):
    """A labelled folder: f0..f3.png with f0_gt.png..f3_gt.png."""
    d = tmp_path_factory.mktemp("labelled")
    for f in frames[1][:8:2]:
        io.write_image(d / f"f{f.index}.png", f.image)
        io.write_image(d / f"f{f.index}_gt.png", f.mask)
    return d


@pytest.fixture(scope="module")
def video(tmp_path_factory, frames):
    p = tmp_path_factory.mktemp("video") / "drive.avi"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    for f in frames[1][:5]:
        vw.write(np.ascontiguousarray(f.image[:, :, ::-1]))
    vw.release()
    return p


# ----------------------------------------------------------------- demo


def test_demo_writes_the_table_and_its_numbers_are_the_methods(tmp_path, capsys):
    out = tmp_path / "demo"
    rc, stdout, err = run(["demo", "--out", out, "--frames", 12, "--size", f"{W}x{H}", "--no-video"], capsys)
    assert rc == 0, err
    assert "| method" in stdout and "IoU %" in stdout and "TARTS (online adaptation)" in stdout
    assert str(out) in stdout
    for name in ("metrics.md", "metrics.csv", "metrics.json", "per_frame.csv"):
        assert (out / name).is_file(), name
    pngs = sorted((out / "plots").glob("*.png"))
    assert {p.name for p in pngs} >= {"generative_cues.png", "generative_posterior.png", "roc.png",
                                       "tarts_fixed_similarity.png", "tarts_adapted_similarity.png",
                                       "iou_per_frame.png"}
    for p in pngs + sorted((out / "overlays").glob("*.png")):
        assert io.read_image(p).shape[2] == 3
    assert no_partial_files(out)
    # The generative row, recomputed: the same scene and frames, the segmenter called directly.
    rec = json.loads((out / "metrics.json").read_text())
    length = 11 * 0.1
    t0 = max(1.0, 0.2 * length)
    scene = synth.default_scene(0, length=length + 12.0, transition=(t0, t0 + 3.0))
    seq = synth.default_sequence(12, width=W, height=H, step=0.1, scene=scene)
    seg = travrs.GenerativeSegmenter()
    ious = []
    for f in seq:
        m = seg.segment(f.image).mask
        ious.append((m & f.mask).sum() / max(1, (m | f.mask).sum()))
    got = rec["methods"]["generative"]["all_frames"]["iou"]
    assert got["mean"] == pytest.approx(np.mean(ious), abs=1e-12)
    assert got["std"] == pytest.approx(np.std(ious), abs=1e-12)
    with open(out / "per_frame.csv") as fh:
        per = list(csv.DictReader(fh))
    assert len(per) == 12 * 3
    gen = [float(r["iou"]) for r in per if r["method"] == "generative"]
    np.testing.assert_allclose(gen, ious, atol=1e-12)


def test_demo_json_is_machine_readable(tmp_path, capsys):
    rc, stdout, _ = run(["demo", "--out", tmp_path / "d", "--frames", 10, "--size", "96x72", "--json",
                         "--no-plots", "--no-video"], capsys)
    assert rc == 0
    rec = json.loads(stdout)  # nothing but the JSON document on stdout
    assert set(rec["methods"]) == {"generative", "TARTS- (fixed prototype)", "TARTS (online adaptation)"}
    for m in rec["methods"].values():
        for k in ("precision", "recall", "f_score", "iou", "accuracy"):
            assert 0.0 <= m["all_frames"][k]["mean"] <= 1.0
    assert all(Path(p).is_file() for p in rec["files"])


@pytest.mark.parametrize("argv, needle", [
    (["--size", "12x8"], "--size"),
    (["--size", "big"], "--size"),
    (["--frames", "3"], "--frames"),
    (["--frames", "1000000000"], "--frames"),
    (["--seed", "-1"], "--seed"),
    (["--threads", "5000"], "--threads"),
    (["--model", "no-such-model.onnx"], "--model"),
])
def test_demo_bad_options_exit_2_and_write_nothing(tmp_path, capsys, argv, needle):
    out = tmp_path / "d"
    rc, stdout, err = run(["demo", "--out", out] + argv, capsys)
    assert rc == 2
    assert needle in err and err.count("\n") == 1
    assert not out.exists()


def test_python_dash_m_travrs_is_the_command(tmp_path):
    """``python -m travrs`` where the console script is not on PATH: the
    same command, its usage errors naming ``travrs``."""
    v = subprocess.run([sys.executable, "-m", "travrs", "--version"], capture_output=True, text=True, timeout=60)
    assert v.returncode == 0 and v.stdout.strip() == travrs.__version__
    bad = subprocess.run([sys.executable, "-m", "travrs", "segment", str(tmp_path / "missing.png"), "--method",
                          "generative", "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.startswith("travrs segment: ") and "missing.png" in bad.stderr
    assert not (tmp_path / "o").exists()


def test_console_script(tmp_path):
    exe = shutil.which("travrs", path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if exe is None:
        pytest.skip("the travrs console script is not installed in this environment")
    v = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    assert v.returncode == 0 and v.stdout.strip() == travrs.__version__
    out = tmp_path / "demo"
    r = subprocess.run([exe, "demo", "--frames", "10", "--size", "96x72", "--no-plots", "--no-video", "--quiet",
                        "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""  # --quiet
    assert (out / "metrics.md").is_file()
    bad = subprocess.run([exe, "segment", str(tmp_path / "missing.png"), "--method", "tarts", "--out",
                          str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "missing.png" in bad.stderr
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------- segment


def test_segment_folder_generative_matches_the_segmenter(tmp_path, capsys, images):
    out = tmp_path / "g"
    rc, stdout, err = run(["segment", images, "--method", "generative", "--out", out, "--figures", 2], capsys)
    assert rc == 0, err
    assert "4 label files left out" in stdout
    assert sorted(p.name for p in (out / "figures").iterdir()) == [
        "f0_cues.png", "f0_posterior.png", "f4_cues.png", "f4_posterior.png"]
    names = sorted(p.stem for p in (out / "masks").glob("*.png"))
    assert names == ["f0", "f2", "f4", "f6"]
    for n in names:
        img = io.read_image(images / f"{n}.png")
        r = travrs.GenerativeSegmenter().segment(img)
        np.testing.assert_array_equal(io.read_label_image(out / "masks" / f"{n}.png") > 127, r.mask)
        np.testing.assert_allclose(np.load(out / "scores" / f"{n}.npy"), r.log_ratio, rtol=0, atol=0)
        assert (out / "maps" / f"{n}.png").is_file() and (out / "overlays" / f"{n}.png").is_file()
    with open(out / "timings.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["name"] for r in rows] == names
    assert all(float(r["segment_s"]) > 0 and float(r["superpixels_s"]) >= 0 for r in rows)
    run_json = json.loads((out / "run.json").read_text())
    assert run_json["frames"] == 4 and run_json["method"] == "generative"
    assert no_partial_files(out)


def test_segment_tarts_image_files_reference_of_another_size(tmp_path, capsys, images, frames):
    seq, fr = frames
    ref = tmp_path / "ref.png"
    io.write_image(ref, seq.reference_image(pixels=48))  # 48×48: not the frames' size, used as it is
    out = tmp_path / "t"
    rc, stdout, err = run(["segment", images / "f0.png", images / "f2.png", "--method", "tarts", "--reference", ref,
                           "--out", out, "--json"], capsys)
    assert rc == 0, err
    assert json.loads(stdout)["frames"] == 2
    seg = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(16), io.read_image(ref))
    for n in ("f0", "f2"):
        r = seg.segment(io.read_image(images / f"{n}.png"))
        np.testing.assert_array_equal(io.read_label_image(out / "masks" / f"{n}.png") > 127, r.mask)
        np.testing.assert_array_equal(np.load(out / "scores" / f"{n}.npy"), r.similarity)


def test_segment_tarts_default_reference_is_the_safe_window_crop(tmp_path, capsys, images):
    out = tmp_path / "t"
    rc, _, err = run(["segment", images / "f0.png", "--method", "tarts", "--out", out, "-q"], capsys)
    assert rc == 0, err
    img = io.read_image(images / "f0.png")
    x, y, w, h = travrs.paper_safe_window(H, W)
    w, h = max(w, 16), max(h, 16)
    x, y = min(x, W - w), min(y, H - h)
    r = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(16), img[y:y + h, x:x + w]).segment(img)
    np.testing.assert_array_equal(io.read_label_image(out / "masks" / "f0.png") > 127, r.mask)


def test_segment_video_writes_an_overlay_video(tmp_path, capsys, video):
    out = tmp_path / "v"
    rc, _, err = run(["segment", video, "--method", "generative", "--temporal", "--out", out], capsys)
    assert rc == 0, err
    assert sorted(p.name for p in (out / "masks").iterdir()) == [f"frame_{i:06d}.png" for i in range(5)]
    n, fps = read_video(out / "overlay.mp4")
    assert n == 5 and fps == pytest.approx(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FPS))
    assert not (out / "overlays").exists()
    assert no_partial_files(out)


@pytest.mark.parametrize("rate", [240.0, 0.5])
def test_a_videos_overlay_keeps_the_videos_own_rate(tmp_path, capsys, frames, rate):
    """A high-speed video (240 fps) and a time-lapse (0.5 fps), 5 frames
    each: the overlay video has the input's rate and one frame per frame,
    so it lasts as long as the input (5/240 s, 10 s). Capped at 120 fps,
    the 240 fps one played at half speed; raised to 1 fps, the time-lapse
    had frames repeated."""
    p = tmp_path / "in.avi"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), rate, (W, H))
    for f in frames[1][:5]:
        vw.write(np.ascontiguousarray(f.image[:, :, ::-1]))
    vw.release()
    out = tmp_path / "v"
    rc, stdout, err = run(["segment", p, "--method", "generative", "--out", out, "--no-maps", "--no-scores",
                           "--json"], capsys)
    assert rc == 0, err
    n, fps = read_video(out / "overlay.mp4")
    assert (n, fps) == (5, pytest.approx(rate))
    assert json.loads(stdout)["video"] == {"path": str(out / "overlay.mp4"), "fps": rate, "frames": 5,
                                           "repeats": 0}


def test_the_overlay_rate_of_each_kind_of_input():
    """A video's own rate where the MPEG-4 writer takes it (at most 65535:
    above, a container's time base rather than a frame rate, 120, the upper
    bound); a live input's and a bag's within 1-120 fps, 10 for a bag
    without one."""

    from travrs.cli.segment import overlay_fps

    cases = [("video", 240.0, 240.0), ("video", 0.5, 0.5), ("video", 65535.0, 65535.0), ("video", 90000.0, 120.0),
             ("live", 240.0, 120.0), ("live", 0.5, 1.0), ("rosbag", 8.2, 8.2), ("rosbag", 5000.0, 120.0),
             ("rosbag", None, 10.0), ("video", float("nan"), 10.0), ("live", 0.0, 10.0)]
    for kind, rate, expected in cases:
        assert overlay_fps(kind, rate) == expected, (kind, rate)


def test_an_interrupted_run_leaves_no_half_written_video(tmp_path, capsys, video, monkeypatch):
    calls = {"n": 0}
    real = travrs.GenerativeSegmenter.segment

    def flaky(self, image, labels=None):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("simulated crash")
        return real(self, image, labels)

    monkeypatch.setattr(travrs.GenerativeSegmenter, "segment", flaky)
    out = tmp_path / "v"
    rc, _, err = run(["segment", video, "--method", "generative", "--out", out], capsys)
    assert rc == 1
    assert "internal error: RuntimeError: simulated crash" in err and "traceback in" in err
    log = Path(err.split("traceback in ")[1].split(";")[0])
    assert "simulated crash" in log.read_text()
    log.unlink()
    assert not (out / "overlay.mp4").exists()
    assert no_partial_files(out)
    assert len(list((out / "masks").iterdir())) == 2  # the two frames done, each complete


def test_a_frame_too_large_for_the_memory_is_one_line_not_an_internal_error(tmp_path, capsys, video, monkeypatch):
    """The kernels raise MemoryError naming the buffer (tests/test_out_of_memory.py):
    the command says so in one line, saves no traceback, and leaves no part file."""
    calls = {"n": 0}
    real = travrs.GenerativeSegmenter.segment
    msg = "felzenszwalb: edge keys of the image graph: out of memory: could not allocate 576000000 bytes (549.3 MiB)"

    def big(self, image, labels=None):
        calls["n"] += 1
        if calls["n"] == 3:
            raise MemoryError(msg)
        return real(self, image, labels)

    monkeypatch.setattr(travrs.GenerativeSegmenter, "segment", big)
    before = set(Path(tempfile.gettempdir()).glob("travrs-segment-*.log"))
    out = tmp_path / "v"
    rc, _, err = run(["segment", video, "--method", "generative", "--out", out], capsys)
    assert rc == 1
    assert err == (f"travrs segment: out of memory: {msg} (the frames are too large for the memory available: "
                   "resize them, or free memory)\n"), err
    assert set(Path(tempfile.gettempdir()).glob("travrs-segment-*.log")) == before
    assert no_partial_files(out) and not (out / "overlay.mp4").exists()


def test_segment_writes_timings_as_it_goes(tmp_path, capsys, frames, monkeypatch):
    """A run of hours keeps no per-frame rows in memory: timings.csv is
    written a row per frame as the frames are done (under a temporary name,
    renamed at the end). At the 13th frame, all but the at most five frames
    still queued for the writer thread are on disk."""
    p = tmp_path / "long.avi"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    for i in range(16):
        vw.write(np.ascontiguousarray(frames[1][i % 5].image[:, :, ::-1]))
    vw.release()
    out = tmp_path / "o"
    seen = {}
    calls = {"n": 0}
    real = travrs.GenerativeSegmenter.segment

    def watching(self, image, labels=None):
        if calls["n"] == 12:
            parts = [q for q in out.iterdir() if q.name.startswith(".timings.csv.")]
            seen["rows"] = [q.read_text().count("\n") - 1 for q in parts]
            seen["final"] = (out / "timings.csv").exists()
        calls["n"] += 1
        return real(self, image, labels)

    monkeypatch.setattr(travrs.GenerativeSegmenter, "segment", watching)
    rc, _, err = run(["segment", p, "--method", "generative", "--out", out, "--no-overlays", "-q"], capsys)
    assert rc == 0, err
    assert len(seen["rows"]) == 1 and seen["rows"][0] >= 12 - 5 and not seen["final"], seen
    with open(out / "timings.csv") as fh:
        assert [int(r["frame"]) for r in csv.DictReader(fh)] == list(range(16))
    assert no_partial_files(out)


def test_segment_video_temporal_matches_the_segmenter_frame_by_frame(tmp_path, capsys, video):
    # Outputs are written on a background thread while the next frame is
    # segmented: each frame's files must still be that frame's results, in
    # order, with the fit carried from frame to frame.
    out = tmp_path / "t"
    rc, _, err = run(["segment", video, "--method", "generative", "--temporal", "--out", out], capsys)
    assert rc == 0, err
    cap = cv2.VideoCapture(str(video))
    seg = travrs.GenerativeSegmenter(temporal=True)
    expected = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        expected.append(seg.segment(np.ascontiguousarray(bgr[:, :, ::-1])))
    cap.release()
    assert len(expected) == 5
    for i, r in enumerate(expected):
        name = f"frame_{i:06d}"
        np.testing.assert_array_equal(io.read_label_image(out / "masks" / f"{name}.png") > 127, r.mask)
        np.testing.assert_array_equal(np.load(out / "scores" / f"{name}.npy"), r.log_ratio)
    with open(out / "timings.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["frame"]) for r in rows] == list(range(5))
    assert [float(r["traversable_fraction"]) for r in rows] == [float(r.mask.mean()) for r in expected]


def test_a_failed_write_stops_the_run_and_leaves_no_half_written_video(tmp_path, capsys, video, monkeypatch):
    from travrs.cli import segment as segment_cmd

    real = segment_cmd._save_npy
    calls = {"n": 0}

    def failing(path, a):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(28, "No space left on device", str(path))
        return real(path, a)

    monkeypatch.setattr(segment_cmd, "_save_npy", failing)
    out = tmp_path / "w"
    rc, _, err = run(["segment", video, "--method", "generative", "--out", out], capsys)
    assert rc == 1
    assert "No space left on device" in err
    log = Path(err.split("traceback in ")[1].split(";")[0])
    log.unlink()
    # The run stopped at the frame whose write failed: nothing after it,
    # no video, no timings, no partial file.
    assert sorted(p.name for p in (out / "scores").iterdir()) == ["frame_000000.npy", "frame_000001.npy"]
    assert len(list((out / "masks").iterdir())) == 3  # the failing frame's mask came before its scores
    assert not (out / "overlay.mp4").exists() and not (out / "timings.csv").exists()
    assert no_partial_files(out)


def test_debug_prints_the_traceback(tmp_path, capsys, images, monkeypatch):
    def boom(self, image, labels=None):
        raise RuntimeError("kaboom")

    monkeypatch.setattr(travrs.GenerativeSegmenter, "segment", boom)
    rc, _, err = run(["segment", images, "--method", "generative", "--out", tmp_path / "o", "--debug"], capsys)
    assert rc == 1
    assert "Traceback (most recent call last)" in err and "kaboom" in err


@pytest.fixture(scope="module")
def bag(tmp_path_factory, frames):
    pytest.importorskip("rosbags")
    pytest.importorskip("scipy")
    sys.path.insert(0, str(Path(__file__).parent))
    import bag_helpers as bh

    seq, fr = frames
    path = bh.write_bag(tmp_path_factory.mktemp("bag") / "run", fr, "ros1", T_base_camera=seq.T_base_camera)
    return path, bh


def test_a_bags_overlay_video_runs_at_the_image_topics_rate_in_real_time(tmp_path, capsys, bag, frames):
    """The bag's images at 10 a second, four of them missing (a camera that
    dropped out for 0.5 s): the video runs at 10 fps, and the frame before
    the gap is repeated for the missing ones, so that the 20 frames fill the
    2.4 s the drive took."""
    path, bh = bag
    seq, fr = frames
    gap = bh.write_bag(tmp_path / "gap", fr[:12] + fr[16:], "ros1", T_base_camera=seq.T_base_camera)
    out = tmp_path / "b"
    rc, stdout, err = run(["segment", gap, "--method", "generative", "--image-topic", bh.IMAGE_TOPIC, "--out", out,
                           "--no-maps", "--no-scores", "--json"], capsys)
    assert rc == 0, err
    count, fps = read_video(out / "overlay.mp4")
    assert fps == pytest.approx(10.0, rel=1e-3)
    np.testing.assert_allclose(timing_stamps(out / "timings.csv"), [f.stamp for f in fr[:12] + fr[16:]], atol=1e-6)
    assert count == len(fr) == 24
    assert json.loads(stdout)["video"]["repeats"] == 4


def test_segment_bag_with_odometry_adapts(tmp_path, capsys, bag, frames):
    path, bh = bag
    seq, fr = frames
    out = tmp_path / "b"
    ref = tmp_path / "ref.png"
    io.write_image(ref, seq.reference_image())
    rc, stdout, err = run(["segment", path, "--method", "tarts", "--reference", ref, "--image-topic", bh.IMAGE_TOPIC,
                           "--odom-topic", bh.ODOM_TOPIC, "--camera-info-topic", bh.INFO_TOPIC,
                           "--base-frame", "base_footprint", "--out", out, "--json", "--figures", 10], capsys)
    assert rc == 0, err
    rec = json.loads(stdout)
    assert rec["frames"] == len(fr)
    figs = sorted(p.name for p in (out / "figures").iterdir())
    assert [f for f in figs if f.endswith("_similarity.png")] == [f"frame_{i:06d}_similarity.png" for i in (0, 10, 20)]
    # The same frames through OnlineAdapter directly: the same number of applied updates and the same masks.
    seg = travrs.PrototypeSegmenter(travrs.HandcraftedBackbone(16), io.read_image(ref))
    ad = travrs.OnlineAdapter(seg, seq.T_base_camera, 0.5, 0.0, camera=seq.camera)
    masks = [ad.step(f.image, f.pose, stamp=f.stamp).mask for f in fr]
    assert rec["updates"]["applied"] == len(ad.applied) > 0
    assert rec["updates"]["due"] == len(ad.updates)
    np.testing.assert_array_equal(io.read_label_image(out / "masks" / "frame_000023.png") > 127, masks[23])
    assert (out / "overlay.mp4").is_file()
    with open(out / "timings.csv") as fh:
        ups = [r["update"] for r in csv.DictReader(fh)]
    assert ups.count("applied") == len(ad.applied)
    # the adaptation figure is written at the figure frames where an update was applied
    expected = [f"frame_{i:06d}_adaptation.png" for i in (0, 10, 20) if ups[i] == "applied"]
    assert [f for f in figs if f.endswith("_adaptation.png")] == expected and expected


@pytest.mark.parametrize("kind", ["ros", "kalibr"])
def test_segment_bag_with_a_calibration_file_in_place_of_camera_info(tmp_path, capsys, bag, frames, kind):
    """--camera FILE gives the camera the bag's CameraInfo would: the same masks."""
    path, bh = bag
    seq, fr = frames
    cam = seq.camera
    K, D = cam.K, [float(v) for v in cam.distortion]
    if kind == "ros":
        calib = tmp_path / "camera.yaml"
        calib.write_text(
            f"image_width: {cam.width}\nimage_height: {cam.height}\n"
            f"distortion_model: {'plumb_bob' if D else repr('')}\n"
            f"camera_matrix: {{rows: 3, cols: 3, data: {[float(v) for v in K.ravel()]}}}\n"
            f"distortion_coefficients: {{rows: 1, cols: {len(D)}, data: {D}}}\n")
        arg = calib
    else:
        assert not np.any(D[4:]) and K[0, 1] == 0  # radtan holds k1 k2 p1 p2, no skew
        lens = f"radtan\n  distortion_coeffs: {D[:4]}" if D else "none"
        calib = tmp_path / "camchain.yaml"
        other = "  camera_model: pinhole\n  intrinsics: [1, 1, 1, 1]\n  resolution: [2, 2]\n  distortion_model: none\n"
        calib.write_text(
            "cam0:\n" + other + "cam1:\n  camera_model: pinhole\n"
            f"  intrinsics: {[float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]}\n"
            f"  resolution: [{cam.width}, {cam.height}]\n  distortion_model: {lens}\n")
        arg = f"{calib}:cam1"
    assert travrs.Camera.from_file(*str(arg).rsplit(":", 1) if kind == "kalibr" else (arg,)) == cam
    ref = tmp_path / "ref.png"
    io.write_image(ref, seq.reference_image())
    outs = {}
    for name, opt in (("info", ["--camera-info-topic", bh.INFO_TOPIC]), ("file", ["--camera", arg])):
        out = tmp_path / name
        rc, stdout, err = run(["segment", path, "--method", "tarts", "--reference", ref, "--image-topic", bh.IMAGE_TOPIC,
                               "--odom-topic", bh.ODOM_TOPIC, "--base-frame", "base_footprint",
                               "--no-overlays", "--json", "--out", out] + opt, capsys)
        assert rc == 0, err
        assert json.loads(stdout)["updates"]["applied"] > 0  # the camera was used
        outs[name] = [io.read_label_image(out / "masks" / f"frame_{i:06d}.png") for i in range(len(fr))]
    for a, b in zip(outs["info"], outs["file"]):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("case", ["both", "without odometry", "missing", "unnamed kalibr camera", "not a bag",
                                  "other image size"])
def test_segment_camera_option_errors(tmp_path, capsys, bag, images, case):
    path, bh = bag
    calib = tmp_path / "camchain.yaml"
    one = "  camera_model: pinhole\n  intrinsics: [300, 300, 40, 30]\n  resolution: [80, 60]\n  distortion_model: none\n"
    calib.write_text("cam0:\n" + one + "cam1:\n" + one)
    common = ["--method", "tarts", "--image-topic", bh.IMAGE_TOPIC]
    argv, needle = {
        "both": ([path] + common + ["--odom-topic", bh.ODOM_TOPIC, "--camera-info-topic", bh.INFO_TOPIC,
                                    "--camera", f"{calib}:cam0"], "--camera, --camera-info-topic: give one"),
        "without odometry": ([path] + common + ["--camera", f"{calib}:cam0"], "--camera: applies with --odom-topic"),
        "missing": ([path] + common + ["--odom-topic", bh.ODOM_TOPIC, "--camera", tmp_path / "nope.yaml"],
                    "--camera: " + str(tmp_path / "nope.yaml") + ": no such file"),
        "unnamed kalibr camera": ([path] + common + ["--odom-topic", bh.ODOM_TOPIC, "--camera", calib],
                                  f"holds cameras cam0, cam1: name one: --camera {calib}:cam0"),
        "not a bag": ([images, "--method", "tarts", "--camera", f"{calib}:cam0"], "--camera: applies to a ROS bag"),
        "other image size": ([path] + common + ["--odom-topic", bh.ODOM_TOPIC, "--camera", f"{calib}:cam1"],
                             "--camera: calibrated for 80×60 but"),
    }[case]
    out = tmp_path / "o"
    rc, _, err = run(["segment"] + argv + ["--out", out], capsys)
    assert rc == 2 and needle in err and err.count("\n") == 1, err
    assert not out.exists()


def test_segment_bag_without_odometry_reads_the_images(tmp_path, capsys, bag, frames):
    path, bh = bag
    out = tmp_path / "b"
    rc, stdout, err = run(["segment", path, "--method", "generative", "--image-topic", bh.IMAGE_TOPIC,
                           "--max-frames", 3, "--out", out, "--no-overlays", "--json"], capsys)
    assert rc == 0, err
    assert json.loads(stdout)["frames"] == 3
    r = travrs.GenerativeSegmenter().segment(frames[1][2].image)
    np.testing.assert_array_equal(io.read_label_image(out / "masks" / "frame_000002.png") > 127, r.mask)
    assert not (out / "overlay.mp4").exists()


def test_segment_bag_unknown_topic_exits_2(tmp_path, capsys, bag):
    path, bh = bag
    out = tmp_path / "b"
    rc, _, err = run(["segment", path, "--method", "tarts", "--image-topic", "/nope", "--odom-topic", bh.ODOM_TOPIC,
                      "--camera-info-topic", bh.INFO_TOPIC, "--out", out], capsys)
    assert rc == 2 and "/nope" in err and "--image-topic" in err
    assert not out.exists()


@pytest.mark.parametrize("case", ["base frame", "no camera-info topic", "no static transforms"])
def test_segment_bag_errors_speak_of_options_not_python_arguments(tmp_path, capsys, bag, frames, case):
    path, bh = bag
    seq, fr = frames
    common = ["--method", "tarts", "--image-topic", bh.IMAGE_TOPIC, "--odom-topic", bh.ODOM_TOPIC]
    if case == "base frame":
        argv = [path] + common + ["--camera-info-topic", bh.INFO_TOPIC, "--base-frame", "nope"]
        needle = "--base-frame: base frame 'nope' is not in the static transforms"
    elif case == "no camera-info topic":
        argv = [path] + common
        needle = "--camera-info-topic: needed with --odom-topic (the bag's CameraInfo topic), or --camera FILE"
    else:
        bare = bh.write_bag(tmp_path / "bare", fr[:3], "ros1", T_base_camera=seq.T_base_camera, with_tf=False)
        argv = [bare] + common + ["--camera-info-topic", bh.INFO_TOPIC]
        needle = "the bag has no static transforms on '/tf_static'"
    rc, _, err = run(["segment"] + argv + ["--out", tmp_path / "o"], capsys)
    assert rc == 2, err
    assert needle in err and err.count("\n") == 1, err
    assert "pass camera=" not in err and "T_base_camera=" not in err
    assert not (tmp_path / "o").exists()


def _garbage(path: Path) -> Path:
    path.write_bytes(b"this is not an image or a video" * 10)
    return path


@pytest.mark.parametrize("case", ["missing", "unreadable", "bad video", "empty folder", "tiny reference", "tiny frame",
                                  "missing reference", "reference for generative", "no such model",
                                  "topic without bag", "two videos"])
def test_segment_bad_input_exits_2_names_it_and_writes_nothing(tmp_path, capsys, images, video, case):
    out = tmp_path / "out"
    args = {"missing": [tmp_path / "nope.png", "--method", "generative"],
            "unreadable": [_garbage(tmp_path / "broken.png"), "--method", "generative"],
            "bad video": [_garbage(tmp_path / "broken.mp4"), "--method", "tarts"],
            "empty folder": [tmp_path, "--method", "generative"],
            "tiny reference": [images / "f0.png", "--method", "tarts", "--reference", tmp_path / "tiny.png"],
            "tiny frame": [images / "f0.png", tmp_path / "tiny.png", "--method", "tarts"],
            "missing reference": [images / "f0.png", "--method", "tarts", "--reference", tmp_path / "none.png"],
            "reference for generative": [images / "f0.png", "--method", "generative", "--reference", images / "f2.png"],
            "no such model": [images / "f0.png", "--method", "tarts", "--model", tmp_path / "m.onnx"],
            "topic without bag": [images / "f0.png", "--method", "tarts", "--image-topic", "/cam"],
            "two videos": [video, video, "--method", "tarts"]}[case]
    needle = {"missing": "nope.png", "unreadable": "broken.png", "bad video": "broken.mp4",
              "empty folder": "no image file", "tiny reference": "tiny.png", "tiny frame": "too small", "missing reference": "none.png",
              "reference for generative": "--reference", "no such model": "m.onnx", "topic without bag": "--image-topic",
              "two videos": "drive.avi"}[case]
    if case == "empty folder":
        tmp_path = tmp_path / "empty"
        tmp_path.mkdir()
        args[0] = tmp_path
        out = tmp_path.parent / "out"
    if case in ("tiny reference", "tiny frame"):
        io.write_image(tmp_path / "tiny.png", np.zeros((8, 40, 3), np.uint8))
    rc, _, err = run(["segment"] + args + ["--out", out], capsys)
    assert rc == 2, err
    assert needle in err, err
    assert err.startswith("travrs segment: ") and err.count("\n") == 1
    assert not out.exists()


def test_segment_without_method_is_a_usage_error(capsys, images):
    with pytest.raises(SystemExit) as e:
        cli.main(["segment", str(images)])
    assert e.value.code == 2
    assert "--method" in capsys.readouterr().err


# ----------------------------------------------------------------- eval


@pytest.fixture
def eval_dirs(tmp_path):
    """Predictions and labels with hand-counted confusions."""
    pred, gt = tmp_path / "pred", tmp_path / "gt"
    pred.mkdir()
    gt.mkdir()
    a_gt = np.zeros((10, 10), np.uint8)
    a_gt[5:] = 255  # 50 traversable
    a_pred = np.zeros((10, 10), bool)
    a_pred[4:] = True  # 60 predicted: TP 50, FP 10
    b_gt = np.zeros((10, 10), np.uint8)
    b_gt[:, :4] = 255  # 40
    b_pred = np.zeros((10, 10), bool)
    b_pred[:, :2] = True  # 20: TP 20, FN 20
    io.write_image(gt / "a_gt.png", a_gt)
    io.write_image(gt / "b_gt.png", b_gt)
    io.write_image(gt / "c_gt.png", b_gt)  # no prediction: left out
    io.write_image(pred / "a.png", a_pred)
    io.write_image(pred / "b_mask.png", b_pred)
    return pred, gt


def test_eval_scores_by_hand(tmp_path, capsys, eval_dirs):
    pred, gt = eval_dirs
    rc, stdout, err = run(["eval", "--pred", pred, "--gt", gt, "--out", tmp_path / "e"], capsys)
    assert rc == 0, err
    assert "| measure" in stdout and "iou" in stdout
    rec = json.loads((tmp_path / "e" / "eval.json").read_text())
    per = {r["name"]: r for r in rec["per_image"]}
    assert set(per) == {"a", "b"} and rec["labels_without_prediction"] == 1
    assert "1 label files without a prediction" in stdout
    assert per["a"]["precision"] == pytest.approx(50 / 60) and per["a"]["recall"] == 1.0
    assert per["a"]["iou"] == pytest.approx(50 / 60) and per["a"]["accuracy"] == pytest.approx(90 / 100)
    assert per["b"]["precision"] == 1.0 and per["b"]["recall"] == pytest.approx(0.5)
    assert per["b"]["f_score"] == pytest.approx(2 * 0.5 / 1.5)
    s = rec["summary"]
    assert s["iou"]["mean"] == pytest.approx((50 / 60 + 0.5) / 2)
    assert s["iou"]["std"] == pytest.approx(abs(50 / 60 - 0.5) / 2)
    assert s["iou"]["pooled"] == pytest.approx(70 / (70 + 10 + 20))
    with open(tmp_path / "e" / "eval.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["name"] for r in rows] == ["a", "b", "mean", "std", "pooled"]
    assert [r["row"] for r in rows] == ["image", "image", "summary", "summary", "summary"]
    assert float(rows[0]["iou"]) == pytest.approx(50 / 60) and rows[0]["tp"] == "50"
    assert float(rows[4]["iou"]) == pytest.approx(70 / 100) and rows[4]["tp"] == ""
    with open(tmp_path / "e" / "eval.csv") as fh:  # the columns before 'row' are where they were
        assert next(csv.reader(fh)) == ["name", "precision", "recall", "f_score", "iou", "accuracy",
                                        "tp", "fp", "fn", "tn", "row"]


def test_eval_csv_tells_an_image_named_mean_from_the_mean(tmp_path, capsys):
    """An image named mean.png gave a row of eval.csv that nothing told from
    the summary row 'mean' (and likewise 'std', 'pooled')."""
    pred, gt = tmp_path / "p", tmp_path / "g"
    pred.mkdir()
    gt.mkdir()
    lab = np.zeros((4, 4), np.uint8)
    lab[2:] = 255
    for name in ("mean", "pooled", "std"):
        io.write_image(gt / f"{name}_gt.png", lab)
        io.write_image(pred / f"{name}.png", lab > 0)
    rc, _, err = run(["eval", "--pred", pred, "--gt", gt, "--out", tmp_path / "e"], capsys)
    assert rc == 0, err
    with open(tmp_path / "e" / "eval.csv") as fh:
        rows = [(r["name"], r["row"], r["tp"]) for r in csv.DictReader(fh)]
    assert rows == [("mean", "image", "8"), ("pooled", "image", "8"), ("std", "image", "8"),
                    ("mean", "summary", ""), ("std", "summary", ""), ("pooled", "summary", "")]


def test_eval_ignore_values_and_protocols(tmp_path, capsys):
    pred, gt = tmp_path / "p", tmp_path / "g"
    pred.mkdir()
    gt.mkdir()
    lab = np.array([[0, 1, 2, 3]] * 4, np.uint8)  # ycor-trail: 1, 3 traversable; 0, 2 ignored
    io.write_image(gt / "x_labels.png", lab)
    m = np.array([[True, True, True, False]] * 4)
    io.write_image(pred / "x.png", m)
    rc, stdout, err = run(["eval", "--pred", pred, "--gt", gt, "--protocol", "ycor-trail", "--json"], capsys)
    assert rc == 0, err
    r = json.loads(stdout)["per_image"][0]
    assert (r["tp"], r["fp"], r["fn"], r["tn"]) == (4, 0, 4, 0)
    # binary protocol with --ignore 0,2: positives are 1 and 3, negatives none
    rc, stdout, _ = run(["eval", "--pred", pred, "--gt", gt, "--ignore", "0", "--json"], capsys)
    r = json.loads(stdout)["per_image"][0]
    assert (r["tp"], r["fp"], r["fn"], r["tn"]) == (8, 0, 4, 0)


def test_eval_roc_from_segment_output(tmp_path, capsys, images):
    out = tmp_path / "g"
    assert run(["segment", images, "--method", "generative", "--out", out, "-q"], capsys)[0] == 0
    rc, stdout, err = run(["eval", "--pred", out, "--gt", images, "--roc", "--json"], capsys)
    assert rc == 0, err
    rec = json.loads(stdout)
    assert rec["name"] == "generative" and rec["images"] == 4
    assert (out / "roc.png").is_file() and (out / "roc.csv").is_file() and (out / "eval.json").is_file()
    # AUC by its definition: P(score of a positive > score of a negative) + ½ P(tie), on all pixels.
    s = np.concatenate([np.load(out / "scores" / f"f{i}.npy").ravel() for i in (0, 2, 4, 6)])
    p = np.concatenate([(io.read_label_image(images / f"f{i}_gt.png") > 0).ravel() for i in (0, 2, 4, 6)])
    sp, sn = np.sort(s[p]), np.sort(s[~p])
    greater = np.searchsorted(sn, sp, side="left").sum()
    ties = (np.searchsorted(sn, sp, side="right") - np.searchsorted(sn, sp, side="left")).sum()
    auc = (greater + 0.5 * ties) / (len(sp) * len(sn))
    assert rec["roc"]["auc"] == pytest.approx(auc, abs=1e-9)
    with open(out / "roc.csv") as f:
        rows = list(csv.reader(f))[1:]
    assert len(rows) == len(np.unique(s)) + 1  # few thresholds: every point


def test_roc_csv_keeps_at_most_about_2000_points():
    from travrs.cli.evaluate import roc_csv_rows
    from travrs.metrics import roc_curve

    for n in (1999, 2000, 2001, 3999, 29696):  # 3999 distinct scores used to give 4000 rows
        s = np.arange(n, dtype=np.int64)
        curve = roc_curve(s, s % 2 == 0)
        rows = roc_csv_rows(curve)
        assert len(rows) <= 2002 and rows[0][0] == "" and rows[-1][1:] == [1.0, 1.0], (n, len(rows))
        assert len(rows) == n + 1 if n <= 2000 else len(rows) >= 1000
        for t, fpr, tpr in rows[1:]:
            assert (fpr, tpr) == curve.at(t)


@pytest.mark.parametrize("case", ["no pred", "no gt", "protocol", "ignore", "no pairs", "roc without scores",
                                  "size mismatch"])
def test_eval_bad_input_exits_2(tmp_path, capsys, eval_dirs, case):
    pred, gt = eval_dirs
    empty = tmp_path / "empty"
    empty.mkdir()
    if case == "size mismatch":
        io.write_image(pred / "a.png", np.zeros((5, 5), bool))
    argv = {"no pred": ["--pred", tmp_path / "nope", "--gt", gt],
            "no gt": ["--pred", pred, "--gt", tmp_path / "nope"],
            "protocol": ["--pred", pred, "--gt", gt, "--protocol", "camvid"],
            "ignore": ["--pred", pred, "--gt", gt, "--ignore", "a,b"],
            "no pairs": ["--pred", empty, "--gt", gt],
            "roc without scores": ["--pred", pred, "--gt", gt, "--roc"],
            "size mismatch": ["--pred", pred, "--gt", gt]}[case]
    needle = {"no pred": "nope", "no gt": "nope", "protocol": "camvid", "ignore": "--ignore", "no pairs": "no predicted mask",
              "roc without scores": "--roc", "size mismatch": "a.png"}[case]
    rc, _, err = run(["eval"] + argv + ["--out", tmp_path / "e"], capsys)
    assert rc == 2 and needle in err, err
    assert not (tmp_path / "e").exists()


# ----------------------------------------------------------------- bench, export, rerun


def test_bench_quick_json(tmp_path, capsys):
    rc, stdout, err = run(["bench", "--quick", "--json", "--out", tmp_path / "b"], capsys)
    assert rc == 0, err
    rec = json.loads(stdout)
    st = rec["generative"]["160x120"]
    assert set(st) == {"superpixels", "descriptors", "cues", "em", "paint", "total"}
    assert all(v >= 0 for v in st.values())
    names = [r[0] for r in rec["slic"]["160x160"]]
    assert names[0] == "travrs.slic" and rec["slic"]["160x160"][0][2] == 1.0
    assert (tmp_path / "b" / "bench.md").read_text().count("|") > 20


def test_bench_bad_repeat(tmp_path, capsys):
    rc, _, err = run(["bench", "--repeat", "0", "--out", tmp_path / "b"], capsys)
    assert rc == 2 and "--repeat" in err
    assert not (tmp_path / "b").exists()


def test_export_dino_is_still_a_command(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["export-dino", "--help"])
    assert e.value.code == 0


def test_no_command_prints_help(capsys):
    assert cli.main([]) == 0
    assert "demo" in capsys.readouterr().out


def test_rerun_recording(tmp_path, capsys, images):
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    rrd = tmp_path / "run.rrd"
    rc, _, err = run(["segment", images, "--method", "tarts", "--out", tmp_path / "o", "--rerun", rrd, "-q"], capsys)
    assert rc == 0, err
    data = rrd.read_bytes()
    assert data[:3] == b"RRF"  # rerun's file magic
    assert b"image/traversable" in data and b"image/rgb" in data
    assert not [p for p in tmp_path.iterdir() if ".part" in p.name]


def test_rerun_missing_gives_the_install_hint(tmp_path, capsys, images, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    out = tmp_path / "o"
    rc, _, err = run(["segment", images, "--method", "tarts", "--out", out, "--rerun", tmp_path / "r.rrd"], capsys)
    assert rc == 2 and "pip install travrs[rerun]" in err
    assert not out.exists()


def test_demo_rerun_records_poses(tmp_path, capsys):
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    rrd = tmp_path / "demo.rrd"
    rc, _, err = run(["demo", "--out", tmp_path / "d", "--frames", 12, "--size", "96x72", "--no-plots", "--no-video",
                      "--rerun", rrd, "-q"], capsys)
    assert rc == 0, err
    data = rrd.read_bytes()
    assert data[:3] == b"RRF" and b"world/robot" in data and b"world/robot/camera/image/traversable" in data


def test_a_failed_run_leaves_no_recording(tmp_path, capsys, images, monkeypatch):
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")

    def boom(self, image):
        raise RuntimeError("kaboom")

    monkeypatch.setattr(travrs.PrototypeSegmenter, "segment", boom)
    rrd = tmp_path / "r.rrd"
    rc, _, err = run(["segment", images, "--method", "tarts", "--out", tmp_path / "o", "--rerun", rrd], capsys)
    assert rc == 1
    assert not rrd.exists() and not [p for p in tmp_path.iterdir() if ".part" in p.name]
    Path(err.split("traceback in ")[1].split(";")[0]).unlink()


def test_segment_and_demo_with_an_onnx_model(tmp_path, capsys, images):
    """--model: a small ViT-shaped ONNX model (random weights, tests/onnx_models.py) through OnnxBackbone."""
    pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    sys.path.insert(0, str(Path(__file__).parent))
    import onnx_models as om

    model = om.vit_model(tmp_path / "vit.onnx", dim=16, blocks=1)
    out = tmp_path / "t"
    rc, _, err = run(["segment", images / "f0.png", "--method", "tarts", "--model", model, "--reference",
                      images / "f2.png", "--out", out, "-q"], capsys)
    assert rc == 0, err
    bb = travrs.OnnxBackbone(model)
    r = travrs.PrototypeSegmenter(bb, io.read_image(images / "f2.png")).segment(io.read_image(images / "f0.png"))
    np.testing.assert_array_equal(io.read_label_image(out / "masks" / "f0.png") > 127, r.mask)
    rc, stdout, err = run(["demo", "--model", model, "--frames", 10, "--size", "96x72", "--no-plots", "--no-video",
                           "--out", tmp_path / "d", "--json"], capsys)
    assert rc == 0, err
    assert "OnnxBackbone" in json.loads(stdout)["backbone"]


def test_a_broken_model_exits_2(tmp_path, capsys, images):
    pytest.importorskip("onnxruntime")
    bad = _garbage(tmp_path / "bad.onnx")
    rc, _, err = run(["segment", images / "f0.png", "--method", "tarts", "--model", bad, "--out", tmp_path / "o"], capsys)
    assert rc == 2 and "--model" in err and "bad.onnx" in err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------- background writer


def test_background_writer_writes_in_order_and_bounds_the_queue():
    import threading

    from travrs.cli._common import BackgroundWriter

    seen = []
    started, gate = threading.Event(), threading.Event()

    def write(i):
        started.set()
        gate.wait()
        seen.append((i, threading.current_thread().name))

    w = BackgroundWriter(write, depth=2)
    w.put(0)
    assert started.wait(5)  # the thread holds item 0 and waits at the gate
    w.put(1)
    w.put(2)  # the queue now holds 2 items: a third put must block
    blocked = threading.Thread(target=w.put, args=(3,))
    blocked.start()
    blocked.join(0.2)
    assert blocked.is_alive()
    gate.set()
    blocked.join(5)
    assert not blocked.is_alive()
    for i in range(4, 50):
        w.put(i)
    w.close()
    w.close()  # twice is fine
    assert [i for i, _ in seen] == list(range(50))
    assert {name for _, name in seen} == {"travrs-writer"}
    with pytest.raises(RuntimeError, match="closed"):
        w.put(99)


def test_background_writer_hands_the_first_error_to_the_caller():
    from travrs.cli._common import BackgroundWriter

    seen = []

    def write(i):
        if i == 3:
            raise OSError("disk full")
        seen.append(i)

    w = BackgroundWriter(write, depth=1)
    with pytest.raises(OSError, match="disk full"):
        for i in range(1000):
            w.put(i)
    with pytest.raises(OSError, match="disk full"):
        w.close()
    assert seen == [0, 1, 2]  # nothing after the failure is written
    with pytest.raises(ValueError, match="depth"):
        BackgroundWriter(print, depth=0)



@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_background_writer_waits_again_after_a_close_cut_short_and_abort_drops_the_rest():
    """A close() cut short by Ctrl-C leaves the thread writing: the next
    close() (or abort()) must wait for it again, not return at once (a
    Thread.join() cut short marks the thread stopped in CPython 3.11 while
    it runs on). abort() lets the item in hand finish and drops the rest."""
    import os
    import signal
    import threading
    import time

    from travrs.cli._common import BackgroundWriter

    seen = []
    started, gate = threading.Event(), threading.Event()

    def write(i):
        if i == 0:
            started.set()
            gate.wait(30)
        seen.append(i)

    w = BackgroundWriter(write, depth=8)
    for i in range(5):
        w.put(i)
    assert started.wait(30)

    def when(cond, then):  # a hang guard only: cond is met at once in a working run
        deadline = time.monotonic() + 30
        while not cond() and time.monotonic() < deadline:
            time.sleep(0.01)
        then()

    threading.Thread(target=when, args=(lambda: w._stop_sent, lambda: os.kill(os.getpid(), signal.SIGINT))).start()
    with pytest.raises(KeyboardInterrupt):
        w.close()  # waits for item 0 at the gate: the SIGINT cuts it short
    threading.Thread(target=when, args=(lambda: w._abort, gate.set)).start()
    w.abort()  # item 0 finished, items 1-4 dropped; nothing runs any more
    assert seen == [0]
    w.close()  # done: returns


# ----------------------------------------------------------------- eval: bad inputs found late, interrupted runs


def _eval_with_scores(tmp_path):
    """A `travrs segment`-like folder (masks/, scores/) of two noisy 64×48
    images (large enough that half a PNG cuts its pixel data) and labels."""
    run_dir, gt = tmp_path / "o", tmp_path / "lab"
    (run_dir / "masks").mkdir(parents=True)
    (run_dir / "scores").mkdir()
    gt.mkdir()
    rng = np.random.default_rng(7)
    for n in ("001", "002"):
        io.write_image(gt / f"{n}_gt.png", (rng.random((48, 64)) > 0.5).astype(np.uint8) * 255)
        io.write_image(run_dir / "masks" / f"{n}.png", rng.random((48, 64)) > 0.5)
        np.save(run_dir / "scores" / f"{n}.npy", rng.random((48, 64)))
    return run_dir, gt


def _no_eval_outputs(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.name.startswith(("eval.", "roc.")) or ".part" in p.name]


def _truncate(path: Path) -> None:
    b = path.read_bytes()
    path.write_bytes(b[: len(b) // 2])


@pytest.mark.parametrize("case", ["nan scores", "empty scores", "truncated mask", "truncated labels"])
@pytest.mark.parametrize("out_opt", [False, True])
def test_eval_bad_input_found_late_exits_2_names_the_file_and_writes_nothing(tmp_path, capsys, case, out_opt):
    run_dir, gt = _eval_with_scores(tmp_path)
    bad = {"nan scores": run_dir / "scores" / "002.npy", "empty scores": run_dir / "scores" / "002.npy",
           "truncated mask": run_dir / "masks" / "002.png", "truncated labels": gt / "002_gt.png"}[case]
    if case == "nan scores":
        s = np.load(bad)
        s[3, 4] = np.nan
        np.save(bad, s)
    elif case == "empty scores":
        bad.write_bytes(b"")
    else:
        _truncate(bad)
    out = tmp_path / "e"
    argv = ["eval", "--pred", run_dir, "--gt", gt] + (["--roc"] if "scores" in case else []) + (["--out", out] if out_opt else [])
    rc, _, err = run(argv, capsys)
    assert rc == 2, err
    ours = [line for line in err.splitlines() if line.startswith("travrs eval: ")]
    assert len(ours) == 1 and err.endswith(ours[0] + "\n"), err  # a decoder may print before it, never after
    assert str(bad) in ours[0], err
    if case == "nan scores":
        assert ours[0] == f"travrs eval: --roc: {bad}: holds NaN values"
    assert "internal error" not in err and "scores[" not in err
    assert not out.exists()
    assert _no_eval_outputs(run_dir), sorted(run_dir.rglob("*"))


def test_eval_interrupted_in_the_roc_plot_leaves_no_output(tmp_path, capsys, monkeypatch):
    from travrs import plots

    run_dir, gt = _eval_with_scores(tmp_path)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(plots, "roc_figure", interrupted)
    rc, _, err = run(["eval", "--pred", run_dir, "--gt", gt, "--roc"], capsys)
    assert rc == 130, err
    assert _no_eval_outputs(run_dir), sorted(run_dir.rglob("*"))


def test_eval_interrupted_while_writing_removes_what_it_wrote(tmp_path, capsys, monkeypatch):
    from travrs import report

    run_dir, gt = _eval_with_scores(tmp_path)

    def interrupted(*a, **k):  # eval.json is the last file written
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_json", interrupted)
    out = tmp_path / "new" / "e"
    rc, _, err = run(["eval", "--pred", run_dir, "--gt", gt, "--roc", "--out", out], capsys)
    assert rc == 130, err
    assert not (tmp_path / "new").exists()
    rc, _, err = run(["eval", "--pred", run_dir, "--gt", gt, "--roc"], capsys)  # into the existing run folder
    assert rc == 130, err
    assert _no_eval_outputs(run_dir), sorted(run_dir.rglob("*"))
    assert (run_dir / "masks").is_dir() and (run_dir / "scores").is_dir()
    monkeypatch.undo()
    rc, _, err = run(["eval", "--pred", run_dir, "--gt", gt, "--roc", "-q"], capsys)
    assert rc == 0, err
    assert sorted(p.name for p in run_dir.iterdir()) == ["eval.csv", "eval.json", "masks", "roc.csv", "roc.png", "scores"]



# ------------------------------------------------- found by fuzzing the CLI


def _truncated_jpeg(path: Path, image: np.ndarray) -> Path:
    ok, enc = cv2.imencode(".jpg", np.ascontiguousarray(image[:, :, ::-1]))
    assert ok
    path.write_bytes(enc.tobytes()[: enc.size // 2])
    return path


@pytest.mark.parametrize("case", ["threads", "compactness", "n-segments", "robot-width", "out under a file",
                                  "dangling out", "rerun folder", "truncated jpeg in folder", "float tiff",
                                  "looping input"])
def test_segment_options_and_inputs_checked_before_anything_is_written(tmp_path, capsys, images, frames, case):
    out = tmp_path / "out"
    img = images / "f0.png"
    (tmp_path / "afile").write_text("x")
    args = {
        "threads": [img, "--method", "generative", "--threads", "100000"],
        "compactness": [img, "--method", "tarts", "--compactness", "nan"],
        "n-segments": [img, "--method", "tarts", "--n-segments", "99999999999999999999"],
        # (a bag with odometry: without, --robot-width has no effect and is refused for that; the
        # range is checked before the bag is opened)
        "robot-width": [tmp_path / "run.bag", "--method", "tarts", "--odom-topic", "/odom", "--robot-width", "inf"],
        "out under a file": [img, "--method", "generative"],
        "dangling out": [img, "--method", "generative"],
        "rerun folder": [img, "--method", "generative", "--rerun", tmp_path],
        "truncated jpeg in folder": [tmp_path / "in", "--method", "generative"],
        "float tiff": [img, tmp_path / "f.tiff", "--method", "generative"],
        "looping input": [tmp_path / "loop.png", "--method", "generative"],
    }[case]
    needle = {"threads": "--threads", "compactness": "--compactness", "n-segments": "--n-segments",
              "robot-width": "--robot-width/--robot-length: expected width > 0",
              "out under a file": "--out", "dangling out": "--out",
              "rerun folder": "--rerun", "truncated jpeg in folder": "b.jpg", "float tiff": "f.tiff",
              "looping input": "loop.png: a symbolic link that leads nowhere"}[case]
    if case == "out under a file":
        out = tmp_path / "afile" / "sub"
    if case == "dangling out":
        out = tmp_path / "loop"
        os.symlink(out, out)  # a link to itself
    if case == "truncated jpeg in folder":
        (tmp_path / "in").mkdir()
        io.write_image(tmp_path / "in" / "a.png", frames[1][0].image)
        _truncated_jpeg(tmp_path / "in" / "b.jpg", frames[1][1].image)
    if case == "looping input":
        os.symlink(tmp_path / "loop.png", tmp_path / "loop.png")
    if case == "float tiff":
        from PIL import Image

        Image.fromarray(np.zeros((H, W), np.float32)).save(tmp_path / "f.tiff")
    rc, _, err = run(["segment"] + args + ["--out", out], capsys)
    assert rc == 2, err
    assert needle in err, err
    assert err.startswith("travrs segment: ") and err.count("\n") == 1, err
    assert err.count(str(needle)) == 1 or needle.startswith("--"), err  # a path said once
    assert not os.path.isdir(out)
    assert not list(tmp_path.glob(".*.part*"))


@pytest.mark.parametrize("ext", [".bmp", ".tif", ".webp", ".ppm"])
def test_segment_names_a_truncated_image_in_one_line_of_stderr(tmp_path, capfd, frames, ext):
    """OpenCV's decoders (and PIL's EXIF warning) used to print their own
    lines before travrs's for a truncated BMP, TIFF, WebP or PPM; the file
    descriptor, not only Python's stream, must carry one line."""
    (tmp_path / "in").mkdir()
    io.write_image(tmp_path / "in" / "a.png", frames[1][0].image)
    bad = tmp_path / "in" / f"b{ext}"
    io.write_image(bad, frames[1][1].image)
    bad.write_bytes(bad.read_bytes()[:-100])
    capfd.readouterr()
    rc, _, err = run(["segment", tmp_path / "in", "--method", "generative", "--out", tmp_path / "out"], capfd)
    assert rc == 2, err
    assert err.startswith(f"travrs segment: {bad}: a truncated ") and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


def _png_with_damaged_idat(path: Path, image: np.ndarray) -> Path:
    """``image`` as a PNG whose IDAT data is corrupted, its CRC left as it
    was (as damage leaves it) and its IEND intact, so not truncated."""
    io.write_image(path, image)
    data = bytearray(path.read_bytes())
    at = data.index(b"IDAT")
    length = int.from_bytes(data[at - 4:at], "big")
    for i in range(at + 4 + 16, at + 4 + length - 4, 7):
        data[i] ^= 0x55
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("where", ["input", "reference"])
def test_a_damaged_png_is_one_line_without_libpngs(tmp_path, capfd, frames, where):
    """A PNG corrupted inside (its IEND intact, so not truncated) made libpng
    print 'IDAT: invalid code ...' before travrs's own line."""
    (tmp_path / "in").mkdir()
    good = tmp_path / "in" / "a.png"
    io.write_image(good, frames[1][0].image)
    bad = _png_with_damaged_idat(tmp_path / "in" / "b.png", frames[1][1].image)
    args = ([tmp_path / "in", "--method", "generative"] if where == "input"
            else [good, "--method", "tarts", "--reference", bad])
    capfd.readouterr()
    rc, _, err = run(["segment"] + args + ["--out", tmp_path / "out"], capfd)
    assert rc == 2, err
    assert err.startswith("travrs segment: ") and err.count("\n") == 1 and "b.png" in err, err
    assert not (tmp_path / "out").exists()


def test_a_damaged_png_gets_the_same_verdict_as_input_and_as_reference(tmp_path, capfd, frames):
    """As --reference, a PNG damaged inside read "not an image file that
    OpenCV can decode", where the same file as an input got PIL's verdict:
    the reference is checked by the inputs' check, the option named first."""
    good = tmp_path / "a.png"
    io.write_image(good, frames[1][0].image)
    bad = _png_with_damaged_idat(tmp_path / "b.png", frames[1][1].image)
    capfd.readouterr()
    rc_input, _, as_input = run(["segment", bad, "--method", "tarts", "--out", tmp_path / "o"], capfd)
    rc_ref, _, as_ref = run(["segment", good, "--method", "tarts", "--reference", bad, "--out", tmp_path / "o"], capfd)
    assert rc_input == rc_ref == 2
    verdict = as_input.removeprefix("travrs segment: ")
    assert verdict.startswith(f"{bad}: not a readable image (") and verdict.count("\n") == 1, as_input
    assert as_ref == f"travrs segment: --reference: {verdict}"
    assert not (tmp_path / "o").exists()


def _bad_image_files(tmp_path: Path, image: np.ndarray) -> dict:
    """One file of each kind the image check refuses, by what is wrong."""
    files = {"junk": tmp_path / "junk.png", "truncated": tmp_path / "cut.png", "damaged": tmp_path / "damaged.png",
             "small": tmp_path / "small.png", "folder": tmp_path / "dir.png", "missing": tmp_path / "gone.png"}
    files["junk"].write_bytes(b"not an image at all")
    io.write_image(files["truncated"], image)
    files["truncated"].write_bytes(files["truncated"].read_bytes()[:-100])
    _png_with_damaged_idat(files["damaged"], image)
    io.write_image(files["small"], image[:4, :4])
    files["folder"].mkdir()
    return files


@pytest.mark.parametrize("threads", [1, 3])
def test_check_images_says_what_read_checked_image_says_of_the_first_bad_file(tmp_path, capfd, frames, threads):
    """The check of a folder's images, decoded on threads: for each kind of
    bad file, the error read_checked_image gives, for the first bad file in
    the input's order whichever thread finishes first, and no decoder's
    lines on stderr."""
    from travrs.sources import InputError, check_images, read_checked_image

    image = frames[1][0].image
    good = [tmp_path / f"good{i}.png" for i in range(4)]
    for g in good:
        io.write_image(g, image)
    bad = _bad_image_files(tmp_path, image)
    capfd.readouterr()
    for kind, b in bad.items():
        with pytest.raises(InputError) as single:
            read_checked_image(b, (8, 8))
        with pytest.raises(InputError) as checked:
            check_images(good[:2] + [b] + good[2:] + [bad["junk"] if kind != "junk" else bad["missing"]], (8, 8),
                         threads=threads)
        assert str(checked.value) == str(single.value), kind
        assert str(checked.value).startswith(str(b)), kind
    check_images(good, (8, 8), threads=threads)  # nothing to say
    assert capfd.readouterr().err == ""


def test_check_images_stops_at_the_first_bad_file(tmp_path, monkeypatch, frames):
    """A bad first file ends the check without decoding the thousand after
    it (only those the threads had already taken)."""
    import time as _time

    from travrs import sources

    real = sources.read_image
    decoded = []

    def slow(p):
        decoded.append(p)
        if p.name != "bad.png":
            _time.sleep(0.02)
        return real(p)

    monkeypatch.setattr(sources, "read_image", slow)
    good = tmp_path / "good.png"
    io.write_image(good, frames[1][0].image)
    (tmp_path / "bad.png").write_bytes(b"junk")
    with pytest.raises(sources.InputError, match="bad.png: not a readable image"):
        sources.check_images([tmp_path / "bad.png"] + [good] * 1000, threads=2)
    assert len(decoded) <= 5


def test_an_image_removed_during_the_run_is_named_once(tmp_path, capsys, frames):
    """A file deleted after the inputs were checked (another process
    cleaning up) used to read "b.png: image file not found: b.png"."""
    from travrs.sources import InputError, open_source

    d = tmp_path / "in"
    d.mkdir()
    for n in ("a", "b"):
        io.write_image(d / f"{n}.png", frames[1][0].image)
    it = iter(open_source([d]))
    next(it)
    (d / "b.png").unlink()
    with pytest.raises(InputError) as e:
        next(it)
    assert str(e.value) == f"{d / 'b.png'}: no such file (it was there when the run started)"


def test_check_images_decodes_only_a_few_files_ahead(tmp_path, monkeypatch, frames):
    """While the first file takes 0.3 s to decode, the other thread may run
    ahead by at most twice the threads (4 files), not through the whole
    folder: a folder of 100,000 images held 100,000 futures."""
    import threading as _threading
    import time as _time

    from travrs import sources

    real = sources.read_image
    started = []
    first_done = _threading.Event()
    ahead_when_first_done = []

    def decode(p):
        started.append(p)
        if len(started) == 1:
            _time.sleep(0.3)
            ahead_when_first_done.append(len(started))
            first_done.set()
        return real(p)

    monkeypatch.setattr(sources, "read_image", decode)
    good = tmp_path / "good.png"
    io.write_image(good, frames[1][0].image[:16, :16])
    sources.check_images([good] * 200, threads=2)
    assert len(started) == 200
    assert ahead_when_first_done[0] <= 4


@pytest.mark.parametrize("method, option", [
    ("generative", ["--threshold", "otsu"]), ("generative", ["--robot-width", "0.7"]), ("generative", ["--no-adapt"]),
    ("generative", ["--n-segments", "200"]), ("tarts", ["--temporal"]), ("tarts", ["--superpixels", "slic"]),
])
def test_an_option_of_the_other_method_is_refused(tmp_path, capsys, images, method, option):
    # They used to be ignored without a word.
    rc, _, err = run(["segment", images / "f0.png", "--method", method, *option, "--out", tmp_path / "o"], capsys)
    assert rc == 2 and err.startswith(f"travrs segment: {option[0]}: applies to --method ") and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, message", [
    # odometry serves TARTS's online adaptation (and a --rerun recording's poses) only
    (["run.bag", "--method", "generative", "--odom-topic", "/odom"],
     "--odom-topic: has no effect with --method generative and no --rerun (odometry drives TARTS's online "
     "adaptation and places the frames in a --rerun recording)"),
    (["run.bag", "--method", "tarts", "--odom-topic", "/odom", "--no-adapt"],
     "--odom-topic: has no effect with --no-adapt and no --rerun"),
    (["f0.png", "--method", "tarts", "--no-adapt"], "--no-adapt: has no effect without --odom-topic"),
    (["f0.png", "--method", "tarts", "--robot-width", "0.7"], "--robot-width: has no effect without online adaptation"),
    (["run.bag", "--method", "tarts", "--odom-topic", "/odom", "--no-adapt", "--robot-length", "1", "--rerun", "r.rrd"],
     "--robot-length: has no effect without online adaptation"),
    # the camera and the base frame serve the poses
    (["run.bag", "--method", "generative", "--camera-info-topic", "/info"],
     "--camera-info-topic: applies with --odom-topic"),
    (["run.bag", "--method", "tarts", "--base-frame", "base_footprint"], "--base-frame: applies with --odom-topic"),
    (["f0.png", "--method", "generative", "--base-frame", "base_footprint"],
     "--base-frame: applies to a ROS bag INPUT only"),
])
def test_segment_refuses_an_option_without_effect(tmp_path, capsys, images, argv, message):
    """Options the run would ignore without a word (--odom-topic with the
    generative model, --no-adapt or the robot's size without adaptation,
    the camera or base frame without odometry) are usage errors naming the
    option and why. (A bag that is not there: the options are judged first.)"""
    args = [images / a if a == "f0.png" else tmp_path / a if a.endswith((".bag", ".rrd")) else a for a in argv]
    rc, _, err = run(["segment", *args, "--out", tmp_path / "o"], capsys)
    assert rc == 2 and err.startswith(f"travrs segment: {message}") and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv", [
    ["--method", "tarts", "--odom-topic", "/odom", "--no-adapt", "--rerun", "r.rrd"],  # poses for the recording
    ["--method", "generative", "--odom-topic", "/odom", "--rerun", "r.rrd"],
    ["--method", "tarts", "--odom-topic", "/odom", "--robot-width", "0.7", "--robot-length", "0.3"],
    ["--method", "tarts"],  # the defaults of options that have none here (the robot's size) are not refused
    ["--method", "generative", "--superpixels", "slic", "--n-segments", "50"],
])
def test_segment_keeps_the_options_that_have_an_effect(argv):
    from travrs.cli import segment

    args = cli.build_parser().parse_args(["segment", "run.bag", *argv])
    segment.method_options(args)  # does not raise
    assert args.threshold == "valley" and args.robot_length in (0.0, 0.3)  # the defaults filled in


@pytest.mark.parametrize("argv, message", [
    (["eval", "--pred", "P", "--gt", "P", "--scores", "P"], "travrs eval: --scores: has no effect without --roc"),
    (["eval", "--pred", "P", "--gt", "P", "--threads", "2"],
     "travrs eval: --threads: has no effect with eval (it sets the worker threads of the Rust kernels, and eval runs "
     "none)"),
    (["bench", "--quick", "--repeat", "5"],
     "travrs bench: --repeat: has no effect with --quick (a smoke run times 3 calls)"),
    (["export-dino", "P", "o.onnx", "--threads", "2"], "travrs export-dino: --threads: has no effect with export-dino"),
    (["export-dino", "P", "o.onnx", "--timm-model", "vit_small_patch16_dinov3.lvd1689m"],
     "travrs export-dino: --timm-model: has no effect with a Hugging Face model directory"),
])
def test_other_commands_refuse_an_option_without_effect(tmp_path, capsys, argv, message):
    """eval's --scores without --roc, bench's --repeat with --quick,
    export-dino's --timm-model with a Hugging Face folder, --threads where no
    Rust kernel runs: each was accepted and ignored."""
    (tmp_path / "P").mkdir()
    args = [tmp_path / a if a in ("P", "o.onnx") else a for a in argv]
    rc, _, err = run([*args, "--out", tmp_path / "o"] if argv[0] != "export-dino" else args, capsys)
    assert rc == 2 and err.startswith(message) and err.count("\n") == 1, err
    assert sorted(q.name for q in tmp_path.iterdir()) == ["P"]


def test_generative_with_slic_takes_n_segments_and_compactness(tmp_path, capsys, images):
    # --n-segments and --compactness were accepted but never reached the generative model's SLIC.
    img = io.read_image(images / "f0.png")
    for n, c in [(60, 10.0), (300, 40.0)]:
        out = tmp_path / f"o{n}"
        argv = ["segment", images / "f0.png", "--method", "generative", "--superpixels", "slic",
                "--n-segments", n, "--compactness", c, "--out", out, "-q"]
        rc, _, err = run(argv, capsys)
        assert rc == 0, err
        want = travrs.GenerativeSegmenter(superpixels="slic", n_segments=n, compactness=c).segment(img).mask
        np.testing.assert_array_equal(io.read_label_image(out / "masks" / "f0.png") > 0, want)


@pytest.mark.parametrize("option", ["--model", "--reference", "--camera", "--out"])
def test_a_folder_or_empty_name_where_a_file_is_expected(tmp_path, capsys, images, option):
    # A folder was called "no such file"; --out '' silently meant ./travrs-out.
    (tmp_path / "adir").mkdir()
    value = "" if option == "--out" else str(tmp_path / "adir")
    args = ["segment", images / "f0.png", "--method", "tarts", option, value]
    if option != "--out":
        args += ["--out", tmp_path / "o"]
    rc, _, err = run(args, capsys)
    want = "expected a folder name, got ''" if option == "--out" else "adir: is a folder, expected a file"
    assert rc == 2 and err.startswith(f"travrs segment: {option}: ") and want in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists() and not os.path.exists("travrs-out")


def test_segment_tarts_on_a_16x16_frame_lowers_n_segments(tmp_path, capsys, frames):
    # The documented minimum (one 16×16 patch) was refused: 400 seeds > 256 pixels.
    small = tmp_path / "t.png"
    io.write_image(small, cv2.resize(frames[1][0].image, (16, 16), interpolation=cv2.INTER_AREA))
    rc, _, err = run(["segment", small, "--method", "tarts", "--out", tmp_path / "o", "-q"], capsys)
    assert rc == 0, err
    mask = io.read_label_image(tmp_path / "o" / "masks" / "t.png")
    assert mask.shape == (16, 16)


def test_segment_warns_when_a_video_ends_before_its_frame_count(tmp_path, capsys, frames):
    p = tmp_path / "v.avi"
    vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    for f in frames[1][:20]:
        vw.write(np.ascontiguousarray(f.image[:, :, ::-1]))
    vw.release()
    data = p.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    cap = cv2.VideoCapture(str(cut))
    announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.release()
    if announced != 20:
        pytest.skip(f"this OpenCV build gives {announced} frames for the cut file's header")
    rc, _, err = run(["segment", cut, "--method", "generative", "--out", tmp_path / "o", "-q"], capsys)
    assert rc == 0, err
    assert "warning" in err and "of the 20 frames" in err and err.count("\n") == 1, err
    n = len(list((tmp_path / "o" / "masks").glob("*.png")))
    assert 0 < n < 20 and f"after {n} of the 20 frames" in err
    rec = json.loads((tmp_path / "o" / "run.json").read_text())
    assert rec["warnings"] and "cut.avi" in rec["warnings"][0]


def test_demo_failing_after_the_frames_leaves_no_video(tmp_path, capsys, monkeypatch):
    # The video was renamed into place as soon as the frame loop ended.
    from travrs.cli import demo

    def fail(*a, **k):
        raise RuntimeError("simulated failure in the plots")

    monkeypatch.setattr(demo, "_plots", fail)
    out = tmp_path / "d"
    rc, _, err = run(["demo", "--out", out, "--frames", "10", "--size", "64x48", "-q"], capsys)
    assert rc == 1 and "simulated failure" in err
    Path(err.split("traceback in ")[1].split(";")[0]).unlink()  # the internal error's log
    assert not (out / "overlays.mp4").exists()
    assert no_partial_files(out)


# ------------------------------------------- stop signals, stdout, outputs


# A CLI process whose generative segmenter stops at its 4th call until a
# signal arrives: the run has started writing (the part files of the video
# and the recording exist) when the test sends the signal.
_STALLED_CLI = """
import sys, time
import travrs
from travrs import cli

real = travrs.GenerativeSegmenter.segment
calls = [0]

def stalled(self, image, labels=None):
    calls[0] += 1
    while calls[0] > 3:
        time.sleep(0.01)
    return real(self, image, labels)

travrs.GenerativeSegmenter.segment = stalled
sys.exit(cli.main(sys.argv[1:]))
"""


def _stop_when(proc, path: Path, sig) -> tuple:
    """Sends ``sig`` to ``proc`` once ``path`` exists; its exit code and stderr."""
    import signal as _signal
    import time

    deadline = time.monotonic() + 120  # a safety net only: the file appears within a second here
    while not path.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            out, err = proc.communicate()
            pytest.fail(f"{path} never appeared (exit {proc.returncode}): {err}")
        time.sleep(0.02)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


def test_sigterm_stops_segment_like_ctrl_c_and_leaves_no_part_file(tmp_path, video):
    import signal as _signal

    out = tmp_path / "o"
    argv = ["segment", str(video), "--method", "generative", "--out", str(out)]
    try:
        import rerun  # noqa: F401

        argv += ["--rerun", str(tmp_path / "run.rrd")]
    except ImportError:
        pass
    proc = subprocess.Popen([sys.executable, "-c", _STALLED_CLI] + argv, stderr=subprocess.PIPE, text=True)
    rc, err = _stop_when(proc, out / "masks" / "frame_000002.png", _signal.SIGTERM)
    assert rc == 128 + _signal.SIGTERM == 143, err
    assert err == "travrs segment: interrupted (SIGTERM)\n", err
    assert no_partial_files(tmp_path)
    assert not (out / "overlay.mp4").exists() and not (tmp_path / "run.rrd").exists()
    assert sorted(p.name for p in (out / "masks").iterdir()) == [f"frame_{i:06d}.png" for i in range(3)]


def test_sighup_stops_demo_like_ctrl_c_and_leaves_no_part_file(tmp_path):
    import signal as _signal

    out = tmp_path / "d"
    argv = ["demo", "--out", str(out), "--frames", "10", "--size", "64x48", "--no-plots"]
    proc = subprocess.Popen([sys.executable, "-c", _STALLED_CLI] + argv, stderr=subprocess.PIPE, text=True)
    rc, err = _stop_when(proc, out / "overlays" / "frame_0000.png", _signal.SIGHUP)
    assert rc == 128 + _signal.SIGHUP == 129, err
    assert err == "travrs demo: interrupted (SIGHUP)\n", err
    assert no_partial_files(tmp_path)
    assert not (out / "overlays.mp4").exists() and not (out / "metrics.json").exists()


def test_a_run_started_under_nohup_survives_sighup(tmp_path):
    """nohup starts a program with SIGHUP ignored so that it outlives its
    terminal; the stop-signal handler used to replace the ignore, and a
    closed terminal then stopped the run (exit 129)."""
    import signal as _signal

    out = tmp_path / "d"
    argv = ["demo", "--out", str(out), "--frames", "10", "--size", "64x48", "--no-plots"]
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from travrs import cli; sys.exit(cli.main(sys.argv[1:]))"]
                            + argv, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: _signal.signal(_signal.SIGHUP, _signal.SIG_IGN))
    rc, err = _stop_when(proc, out / "overlays" / "frame_0000.png", _signal.SIGHUP)
    assert rc == 0, err
    assert (out / "metrics.json").is_file() and no_partial_files(tmp_path)


def test_the_stop_signal_handlers_are_the_callers_again_after_main(tmp_path, capsys, images, monkeypatch):
    import signal as _signal

    before = {s: _signal.getsignal(s) for s in (_signal.SIGTERM, _signal.SIGHUP)}
    during = {}
    real = travrs.GenerativeSegmenter.segment

    def spy(self, image, labels=None):
        during.update({s: _signal.getsignal(s) for s in before})
        return real(self, image, labels)

    monkeypatch.setattr(travrs.GenerativeSegmenter, "segment", spy)
    rc, _, err = run(["segment", images / "f0.png", "--method", "generative", "--out", tmp_path / "o", "-q"], capsys)
    assert rc == 0, err
    assert all(during[s] is not before[s] for s in before)  # the run's own handler
    assert {s: _signal.getsignal(s) for s in before} == before
    rc, _, _ = run(["bench", "--repeat", "0", "--out", tmp_path / "b"], capsys)  # a refused run too
    assert rc == 2 and {s: _signal.getsignal(s) for s in before} == before


def _cli(argv, tmp_path: Path, stdout) -> subprocess.CompletedProcess:
    """The CLI in a subprocess with ``stdout``, its logs kept in ``tmp_path / "tmp"``."""
    (tmp_path / "tmp").mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(tmp_path / "tmp"))
    return subprocess.run([sys.executable, "-c", "import sys; from travrs import cli; sys.exit(cli.main(sys.argv[1:]))"]
                          + [str(a) for a in argv], stdout=stdout, stderr=subprocess.PIPE, text=True, env=env,
                          timeout=300)


def _closed_pipe():
    """The write end of a pipe whose reader has gone (as ``| head -c 5`` once head has its bytes)."""
    r, w = os.pipe()
    os.close(r)
    return w


@pytest.mark.parametrize("command", ["segment --json", "segment", "eval", "version"])
def test_a_closed_stdout_stops_quietly_with_141(tmp_path, images, eval_dirs, command):
    pred, gt = eval_dirs
    argv = {"segment --json": ["segment", images, "--method", "generative", "--out", tmp_path / "o", "--json"],
            "segment": ["segment", images, "--method", "generative", "--out", tmp_path / "o"],
            "eval": ["eval", "--pred", pred, "--gt", gt, "--out", tmp_path / "e"],
            "version": ["--version"]}[command]
    w = _closed_pipe()
    try:
        r = _cli(argv, tmp_path, w)
    finally:
        os.close(w)
    assert r.returncode == 141, r.stderr
    assert r.stderr == ""  # no traceback, no "internal error", no "Exception ignored ... BrokenPipeError"
    assert not list((tmp_path / "tmp").iterdir())  # no log
    assert no_partial_files(tmp_path)


@pytest.mark.parametrize("command", ["segment --json", "eval"])
def test_a_full_stdout_is_one_line_and_exit_1(tmp_path, images, eval_dirs, command):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full on this system")
    pred, gt = eval_dirs
    argv = {"segment --json": ["segment", images, "--method", "generative", "--out", tmp_path / "o", "--json"],
            "eval": ["eval", "--pred", pred, "--gt", gt, "--out", tmp_path / "e"]}[command]
    with open("/dev/full", "w") as full:
        r = _cli(argv, tmp_path, full)
    name = argv[0]
    assert r.returncode == 1, r.stderr
    assert r.stderr == f"travrs {name}: cannot write to stdout (No space left on device)\n", r.stderr
    assert not list((tmp_path / "tmp").iterdir())  # no log: the cause is known
    assert no_partial_files(tmp_path)


@pytest.mark.parametrize("cut", [0.5, 0.01])
def test_a_truncated_bag_is_named_once(tmp_path, capsys, bag, cut):
    path, bh = bag
    data = path.read_bytes()
    trunc = tmp_path / "trunc.bag"
    trunc.write_bytes(data[: int(len(data) * cut)])
    rc, _, err = run(["segment", trunc, "--method", "generative", "--out", tmp_path / "o"], capsys)
    assert rc == 2, err
    assert err.startswith(f"travrs segment: {trunc}: not a ROS bag that rosbags can read (") and err.count("\n") == 1, err
    assert err.count("not a ROS bag") == 1 and err.count(str(trunc)) == 1, err
    assert not (tmp_path / "o").exists()


def _avi_cut_before_last_frames(path: Path, frames, k: int) -> Path:
    """A 20-frame MJPG AVI cut just before its last ``k`` frame chunks, so
    that its header still announces 20 frames."""
    full = path.with_name("full.avi")
    vw = cv2.VideoWriter(str(full), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (W, H))
    for f in frames[:20]:
        vw.write(np.ascontiguousarray(f.image[:, :, ::-1]))
    vw.release()
    data = full.read_bytes()
    movi, end = data.find(b"movi"), data.find(b"idx1")
    chunks = [i for i in range(movi, end) if data.startswith(b"00dc", i)]
    path.write_bytes(data[: chunks[-k]])
    return path


@pytest.mark.parametrize("short", [1, 2])
def test_a_video_one_frame_short_of_its_announced_count_is_not_called_truncated(tmp_path, capsys, frames, short):
    cut = _avi_cut_before_last_frames(tmp_path / "cut.avi", frames[1], short)
    cap = cv2.VideoCapture(str(cut))
    announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    readable = 0
    while cap.read()[0]:
        readable += 1
    cap.release()
    if (announced, readable) != (20, 20 - short):
        pytest.skip(f"this OpenCV build reads {readable} of {announced} announced frames from the cut file")
    rc, _, err = run(["segment", cut, "--method", "generative", "--out", tmp_path / "o", "-q", "--no-overlays"], capsys)
    assert rc == 0, err
    assert len(list((tmp_path / "o" / "masks").glob("*.png"))) == 20 - short
    warnings = json.loads((tmp_path / "o" / "run.json").read_text())["warnings"]
    if short == 1:  # an estimate one too high, as OpenCV gives for real videos
        assert err == "" and warnings == [], err
    else:
        assert err.count("\n") == 1 and "after 18 of the 20 frames" in err, err
        assert len(warnings) == 1


def test_the_corridor_video_reads_without_a_truncation_warning(shared_data):
    from travrs.sources import open_source

    p = shared_data / "corridor-video" / "corridor_160x120.avi"
    if not p.is_file():
        pytest.skip(f"{p} not found")
    src = open_source([p])
    n = sum(1 for _ in src)
    assert n == 2476  # the data README's count; OpenCV announces 2477
    assert src.warnings == []


def _ros_calibration(path: Path, cam) -> Path:
    """``cam`` as a ROS calibration YAML (what ``--camera FILE`` reads)."""
    K, D = cam.K, [float(v) for v in cam.distortion]
    path.write_text(
        f"image_width: {cam.width}\nimage_height: {cam.height}\n"
        f"distortion_model: {'plumb_bob' if D else repr('')}\n"
        f"camera_matrix: {{rows: 3, cols: 3, data: {[float(v) for v in K.ravel()]}}}\n"
        f"distortion_coefficients: {{rows: 1, cols: {len(D)}, data: {D}}}\n")
    return path


@pytest.mark.parametrize("camera_from", ["--camera", "--camera-info-topic"])
def test_a_bag_whose_frames_change_size_midway_is_named_in_option_words(tmp_path, capsys, bag, frames, camera_from):
    import types

    path, bh = bag
    seq, fr = frames
    # frames 0-5 at the calibrated 128×96, then 64×48 (the camera info stays 128×96)
    changed = [types.SimpleNamespace(stamp=f.stamp, pose=f.pose, camera=f.camera,
                                     image=f.image if f.index < 6 else cv2.resize(f.image, (W // 2, H // 2)))
               for f in fr[:10]]
    resized = bh.write_bag(tmp_path / "resized", changed, "ros1", T_base_camera=seq.T_base_camera)
    opt = (["--camera", _ros_calibration(tmp_path / "camera.yaml", seq.camera)] if camera_from == "--camera"
           else ["--camera-info-topic", bh.INFO_TOPIC])
    out = tmp_path / "o"
    rc, _, err = run(["segment", resized, "--method", "tarts", "--image-topic", bh.IMAGE_TOPIC, "--odom-topic",
                      bh.ODOM_TOPIC, "--base-frame", "base_footprint", "--out", out] + opt, capsys)
    assert rc == 2, err
    assert err.startswith(f"travrs segment: {camera_from}: calibrated for {W}×{H} but '{bh.IMAGE_TOPIC}' has "
                          f"{W // 2}×{H // 2} images") and err.count("\n") == 1, err
    assert "camera=" not in err and "rescaled" not in err, err
    assert no_partial_files(out)


def _tree(folder: Path) -> dict:
    """Every path under ``folder`` with its kind and, for files, its bytes."""
    return {str(q.relative_to(folder)): (q.read_bytes() if q.is_file() else "dir") for q in sorted(folder.rglob("*"))}


@contextlib.contextmanager
def _unwritable(folder: Path):
    """``folder`` made unwritable for this process (chattr +i for root, on
    whom permission bits have no hold; chmod otherwise); skips the test
    where neither takes."""
    root = os.geteuid() == 0
    if root:
        made = subprocess.run(["chattr", "+i", str(folder)], capture_output=True).returncode == 0
    else:
        folder.chmod(0o555)
        made = True
    try:
        if not made or os.access(folder, os.W_OK):
            pytest.skip(f"cannot make {folder} unwritable here")
        yield
    finally:
        if root:
            subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
        else:
            folder.chmod(0o755)


@pytest.mark.parametrize("case", ["masks is a file", "run.json is a folder", "timings.csv is a folder",
                                  "a mask is a folder", "masks unwritable", "overlay video is a folder",
                                  "eval.json is a folder", "bench.json is a folder", "metrics.json is a folder"])
def test_an_output_blocked_inside_an_existing_out_is_refused_before_anything_is_written(
        tmp_path, capsys, images, video, eval_dirs, case):
    out = tmp_path / "o"
    out.mkdir()
    blocked = {"masks is a file": "masks", "run.json is a folder": "run.json", "timings.csv is a folder": "timings.csv",
               "a mask is a folder": "masks/f2.png", "masks unwritable": "masks",
               "overlay video is a folder": "overlay.mp4", "eval.json is a folder": "eval.json",
               "bench.json is a folder": "bench.json", "metrics.json is a folder": "metrics.json"}[case]
    if case == "masks is a file":
        (out / "masks").write_text("not a folder")
    else:
        (out / blocked).mkdir(parents=True)
    pred, gt = eval_dirs
    command, argv = {
        "eval.json is a folder": ("eval", ["--pred", pred, "--gt", gt]),
        "bench.json is a folder": ("bench", ["--quick"]),
        "metrics.json is a folder": ("demo", ["--frames", 10, "--size", "64x48"]),
        "overlay video is a folder": ("segment", [video, "--method", "generative"]),
    }.get(case, ("segment", [images, "--method", "generative"]))
    before = _tree(out)
    with _unwritable(out / "masks") if case == "masks unwritable" else contextlib.nullcontext():
        rc, _, err = run([command] + argv + ["--out", out], capsys)
    assert rc == 2, err
    assert err.startswith(f"travrs {command}: --out: ") and err.count("\n") == 1, err
    assert str(out / blocked) in err, err
    assert _tree(out) == before  # nothing written, nothing made
    assert not list(tmp_path.rglob("*.part*"))


@pytest.mark.parametrize("case", ["folder in masks", "reference in overlays"])
def test_inputs_the_outputs_would_overwrite_are_refused(tmp_path, capsys, images, case):
    out = tmp_path / "o"
    if case == "folder in masks":
        (out / "masks").mkdir(parents=True)
        for q in sorted(images.glob("f?.png")):
            shutil.copy(q, out / "masks" / q.name)
        argv, victim = [out / "masks", "--method", "generative"], out / "masks" / "f0.png"
    else:  # the overlay of frame f2 would replace the reference f2.png
        (out / "overlays").mkdir(parents=True)
        ref = out / "overlays" / "f2.png"
        shutil.copy(images / "f2.png", ref)
        argv, victim = [images, "--method", "tarts", "--reference", ref], ref
    before = _tree(out)
    rc, _, err = run(["segment"] + argv + ["--out", out], capsys)
    assert rc == 2, err
    assert err == (f"travrs segment: --out: {victim} is an input of this run and would be overwritten by its output; "
                   "choose another --out\n"), err
    assert _tree(out) == before


def test_rerun_time_is_a_date_for_a_bag(tmp_path, capsys, monkeypatch, bag):
    """A bag's header stamps count from the Unix epoch: the recording's time
    timeline shows dates (rerun's ``timestamp``), not a duration of decades."""
    rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    path, bh = bag
    kinds = set()
    real = rr.RecordingStream.set_time

    def spy(self, timeline, **kw):
        if timeline == "time":
            kinds.update(kw)
        return real(self, timeline, **kw)

    monkeypatch.setattr(rr.RecordingStream, "set_time", spy)
    rc, _, err = run(["segment", path, "--method", "generative", "--image-topic", bh.IMAGE_TOPIC,
                      "--out", tmp_path / "o", "--rerun", tmp_path / "b.rrd", "-q"], capsys)
    assert rc == 0, err
    assert kinds == {"timestamp"}


def test_a_refused_input_leaves_no_folder_for_the_rerun_recording(tmp_path, capsys, bag, frames):
    """--rerun's folders are made with the output folder, once a frame is segmented."""
    pytest.importorskip("rerun", reason="rerun-sdk is not installed (pip install travrs[rerun])")
    path, bh = bag
    seq, fr = frames
    depth = bh.write_bag(tmp_path / "depth", fr[:3], "ros1", encoding="16UC1", T_base_camera=seq.T_base_camera)
    rrd = tmp_path / "rec" / "new" / "sub" / "x.rrd"
    rc, _, err = run(["segment", depth, "--method", "generative", "--image-topic", bh.IMAGE_TOPIC,
                      "--out", tmp_path / "o", "--rerun", rrd], capsys)
    assert rc == 2 and "16UC1" in err and err.count("\n") == 1, err
    assert not (tmp_path / "rec").exists() and not (tmp_path / "o").exists()
