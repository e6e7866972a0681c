"""travrs.io: atomic writes."""

from __future__ import annotations

import os
import stat
import sys

import cv2
import numpy as np
import pytest

from travrs import io
from travrs.cli._common import AtomicVideoWriter


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX file modes")
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_files_get_the_mode_of_any_new_file(tmp_path, umask):
    # mkstemp's 0600 used to survive the rename: outputs unreadable by others.
    old = os.umask(umask)
    try:
        written = [
            io.write_bytes_atomic(tmp_path / "a.bin", b"x"),
            io.write_text_atomic(tmp_path / "sub" / "b.txt", "y"),
            io.write_image(tmp_path / "c.png", np.zeros((4, 5), bool)),
        ]
        video = AtomicVideoWriter(tmp_path / "v.avi", 5.0, (16, 16))
        video.write(np.zeros((16, 16, 3), np.uint8))
        video.close(True)
        written.append(video.path)
        plain = tmp_path / "plain"
        plain.write_bytes(b"")  # what open() gives under this umask
        want = stat.S_IMODE(plain.stat().st_mode)
    finally:
        os.umask(old)
    assert want == 0o666 & ~umask
    for p in written:
        assert stat.S_IMODE(p.stat().st_mode) == want, p
    assert not list(tmp_path.rglob("*.part*"))


def test_read_label_image_returns_values_untouched_or_refuses(tmp_path):
    from PIL import Image

    grey_rgb = np.zeros((2, 3, 3), np.uint8)
    grey_rgb[0, 1] = 7
    Image.fromarray(grey_rgb).save(tmp_path / "grey_as_rgb.png")
    np.testing.assert_array_equal(io.read_label_image(tmp_path / "grey_as_rgb.png"), grey_rgb[..., 0])
    pal = Image.fromarray(np.array([[0, 3, 5]], np.uint8), mode="P")
    pal.putpalette([0, 0, 0, 255, 0, 0, 0, 255, 0, 0, 0, 255, 9, 9, 9, 1, 2, 3] * 2)
    pal.save(tmp_path / "pal.png")
    np.testing.assert_array_equal(io.read_label_image(tmp_path / "pal.png"), [[0, 3, 5]])
    # Colours and floats used to come back as luminance / truncated values.
    colour = np.zeros((1, 2, 3), np.uint8)
    colour[0, 0] = (255, 0, 0)
    colour[0, 1] = (0, 0, 255)
    Image.fromarray(colour).save(tmp_path / "colour.png")
    with pytest.raises(ValueError, match="colour.png: a colour label image"):
        io.read_label_image(tmp_path / "colour.png")
    Image.fromarray(np.array([[0.5, 2.7]], np.float32)).save(tmp_path / "f.tiff")
    with pytest.raises(ValueError, match="f.tiff: pixels of mode 'F' are not labels"):
        io.read_label_image(tmp_path / "f.tiff")
    (tmp_path / "junk.png").write_bytes(b"not an image")
    with pytest.raises(ValueError, match="junk.png: not a readable label image"):
        io.read_label_image(tmp_path / "junk.png")
    io.write_image(tmp_path / "big.png", np.random.default_rng(0).integers(0, 256, (64, 64), dtype=np.uint8))
    data = (tmp_path / "big.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="cut.png: not a readable label image"):
        io.read_label_image(tmp_path / "cut.png")


def test_write_image_refuses_empty_images_and_unknown_formats(tmp_path):
    with pytest.raises(ValueError, match="^image: expected at least one pixel"):
        io.write_image(tmp_path / "e.png", np.zeros((0, 0), np.uint8))
    with pytest.raises(ValueError, match="a.xyz: OpenCV cannot encode images as .xyz"):
        io.write_image(tmp_path / "a.xyz", np.zeros((4, 4, 3), np.uint8))
    assert not list(tmp_path.iterdir())


def test_read_image_refuses_a_truncated_jpeg_on_every_opencv(tmp_path):
    """OpenCV before 4.11 decodes a truncated JPEG, grey-padded, without an
    error; read_image refuses it whatever the version. Bytes appended after a
    complete JPEG (as some cameras write) are not damage."""
    import cv2

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    ok, enc = cv2.imencode(".jpg", img)
    assert ok
    data = enc.tobytes()
    whole = tmp_path / "whole.jpg"
    whole.write_bytes(data)
    want = io.read_image(whole)
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.raises(ValueError, match=r"cut\.jpg: "):
        io.read_image(cut)
    tail = tmp_path / "tail.jpg"
    tail.write_bytes(data + b"TRAILER-DATA" * 10)
    np.testing.assert_array_equal(io.read_image(tail), want)
    padded = tmp_path / "padded.jpg"
    padded.write_bytes(data + b"\0" * 100)
    np.testing.assert_array_equal(io.read_image(padded), want)


def test_read_image_refuses_a_truncated_png_before_libpng_prints(tmp_path, capfd):
    import cv2

    img = np.random.default_rng(4).integers(0, 256, (40, 50, 3), dtype=np.uint8)
    ok, enc = cv2.imencode(".png", img)
    data = enc.tobytes()
    cut = tmp_path / "cut.png"
    cut.write_bytes(data[: len(data) // 2])
    capfd.readouterr()
    with pytest.raises(ValueError, match=r"cut\.png: a truncated PNG \(it has no IEND chunk\)"):
        io.read_image(cut)
    assert capfd.readouterr().err == ""  # libpng said nothing: OpenCV never saw the file
    tail = tmp_path / "tail.png"
    tail.write_bytes(data + b"extra")
    np.testing.assert_array_equal(io.read_image(tail), img[:, :, ::-1])  # imencode took it as BGR


def _encodings(img: np.ndarray):
    """(name, file bytes) of ``img`` in every format read_image checks for
    truncation, written by OpenCV and by PIL (whose TIFFs put the image
    directory first, where OpenCV's put it last)."""
    import io as _io

    import cv2
    from PIL import Image

    grey = img.ndim == 2
    bgr = img if grey else np.ascontiguousarray(img[:, :, ::-1])
    for ext in ["bmp", "tif", "webp", "png", "jpg", "pgm" if grey else "ppm"]:
        yield f"opencv .{ext}", cv2.imencode("." + ext, bgr)[1].tobytes()
    yield "opencv 16-bit .tif", cv2.imencode(".tif", bgr.astype(np.uint16) * 257)[1].tobytes()
    yield "opencv 16-bit .pgm/.ppm", cv2.imencode(".pgm" if grey else ".ppm", bgr.astype(np.uint16) * 257)[1].tobytes()
    pil = Image.fromarray(img)
    for fmt, kw in [("BMP", {}), ("TIFF", {}), ("TIFF", {"compression": "tiff_lzw"}), ("WEBP", {"lossless": True}),
                    ("PPM", {}), ("PNG", {})]:
        buf = _io.BytesIO()
        pil.save(buf, format=fmt, **kw)
        yield f"PIL {fmt} {kw}", buf.getvalue()
    for mode in ["1", "P"]:  # a 1-bit PBM; a palette BMP
        buf = _io.BytesIO()
        pil.convert(mode).save(buf, format="PPM" if mode == "1" else "BMP")
        yield f"PIL {mode}", buf.getvalue()


@pytest.mark.parametrize("shape", [(37, 51, 3), (37, 51)])
def test_read_image_refuses_every_truncated_file_before_opencv_prints(tmp_path, capfd, shape):
    """A file cut anywhere after its first byte (in its header, in its
    pixels, one byte short) is refused as truncated, by its own format's
    rule, before OpenCV's decoders print to stderr; the whole file, or the
    whole file with bytes appended, reads as before."""
    import cv2

    img = np.random.default_rng(5).integers(0, 256, shape, dtype=np.uint8)
    f = tmp_path / "f"
    for name, data in _encodings(img):
        f.write_bytes(data)
        whole = io.read_image(f)
        if name.startswith("opencv .") and not name.endswith(".jpg") and not name.endswith(".webp"):  # lossless
            want = img if img.ndim == 3 else np.repeat(img[:, :, None], 3, axis=2)
            np.testing.assert_array_equal(whole, want, err_msg=name)
        f.write_bytes(data + b"appended" * 8)
        np.testing.assert_array_equal(io.read_image(f), whole, err_msg=name)
        cuts = sorted({*range(2, 48), len(data) // 3, len(data) // 2, *range(len(data) - 40, len(data))})
        capfd.readouterr()
        for cut in cuts:
            f.write_bytes(data[:cut])
            with pytest.raises(ValueError, match=r"^\S+/f: a (damaged or )?truncated ") as e:
                io.read_image(f)
            assert e.type.__name__ == "TruncatedImageError", (name, cut, e.value)
        assert capfd.readouterr().err == "", name  # no decoder spoke: OpenCV never saw a cut file


def test_read_image_applies_the_exif_orientation(tmp_path):
    """A JPEG whose EXIF says 'rotate 90° clockwise' (tag 0x0112 = 6, as
    phones write portrait photos) came back sideways; PIL's exif_transpose
    is the reference."""
    import io as _io

    from PIL import Image, ImageOps

    img = np.zeros((20, 40, 3), np.uint8)
    img[:5, :10] = (250, 0, 0)
    pil = Image.fromarray(img)
    exif = pil.getexif()
    exif[0x0112] = 6
    buf = _io.BytesIO()
    pil.save(buf, format="JPEG", exif=exif.tobytes(), quality=95)
    (tmp_path / "p.jpg").write_bytes(buf.getvalue())
    got = io.read_image(tmp_path / "p.jpg")
    with Image.open(tmp_path / "p.jpg") as im:
        want = np.asarray(ImageOps.exif_transpose(im).convert("RGB"))
    assert got.shape == want.shape == (40, 20, 3)
    assert np.abs(got.astype(int) - want.astype(int)).max() <= 8  # two JPEG decoders
    assert got[:10, -5:, 0].mean() > 200 and got[-10:, :5, 0].mean() < 50  # the red corner went top right


def test_16_bit_files_and_bag_messages_scale_alike(tmp_path):
    """read_image took v >> 8 and bag messages round(v·255/65535): the same
    16-bit PNG came out one grey level apart by the path that read it."""
    import types

    import cv2

    from travrs import rosbag

    v = np.arange(0, 65536, 7, dtype=np.uint16)[: 96 * 64].reshape(96, 64)
    ok, enc = cv2.imencode(".png", v)
    (tmp_path / "g.png").write_bytes(enc.tobytes())
    want = np.round(v.astype(np.float64) * 255 / 65535).astype(np.uint8)
    got = io.read_image(tmp_path / "g.png")
    np.testing.assert_array_equal(got[..., 0], want)
    msg = types.SimpleNamespace(format="mono16; png compressed mono16", data=enc.tobytes())
    np.testing.assert_array_equal(rosbag.decode_image(msg), got)


def test_a_pnm_header_with_long_comments_is_read(tmp_path):
    """A valid PGM whose header holds two 60-character '####' banners: the
    truncation check's PNM patterns backtracked exponentially on it (the read
    never returned); damaged headers of spaces did the same."""
    from travrs import _truncation

    img = np.random.default_rng(6).integers(0, 256, (48, 64), dtype=np.uint8)
    header = b"P5\n" + b"#" * 60 + b"\n" + b"#" * 60 + b"\n# " + b"c" * 150 + b"\n64 48\n255\n"
    (tmp_path / "banner.pgm").write_bytes(header + img.tobytes())
    np.testing.assert_array_equal(io.read_image(tmp_path / "banner.pgm"), np.repeat(img[:, :, None], 3, axis=2))
    short = b"P5\n# a comment\n64 48\n255\n" + img.tobytes()
    assert _truncation._declared_size(short) == ("PNM", len(short))
    assert _truncation._declared_size(b"P5\n" + b"#" * 64 + b"\n\x01")[1] == 0  # not a header: the decoder's
    assert _truncation._declared_size(b"P5" + b" " * 64 + b"x")[1] == 0
    assert _truncation._declared_size(b"P6\n64 48\n25")[1] > 11  # cut inside maxval: truncated


def test_a_part_file_is_renamed_on_success_and_deleted_otherwise(tmp_path):
    out = tmp_path / "sub" / "o.bin"
    with io.PartFile(out, ".part.bin") as part:
        assert part.tmp.parent == out.parent and part.tmp.name.startswith(".o.bin.") and part.tmp.name.endswith(".part.bin")
        part.tmp.write_bytes(b"new")
        assert not out.exists()
    assert out.read_bytes() == b"new" and part.finish() == out  # a second finish does nothing
    with pytest.raises(RuntimeError, match="failed"):
        with io.PartFile(out) as part:
            part.tmp.write_bytes(b"half")
            raise RuntimeError("the writing failed")
    assert out.read_bytes() == b"new"  # the old output is untouched
    io.PartFile(out).finish(False)
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "x").write_bytes(b"")
    bad = io.PartFile(tmp_path / "d")  # a folder that is not empty cannot be replaced by a file
    with pytest.raises(OSError):
        bad.finish(True)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["d", "o.bin", "sub", "x"]


class _FailingRelease:
    def release(self):
        raise OSError("disk full")


def test_writers_that_cannot_finish_leave_no_part_file(tmp_path):
    from travrs import report

    video = AtomicVideoWriter(tmp_path / "v.avi", 5.0, (16, 16))
    video.write(np.zeros((16, 16, 3), np.uint8))
    real, video._w = video._w, _FailingRelease()
    with pytest.raises(OSError, match="disk full"):
        video.close(True)
    real.release()
    video.close(True)  # closed already: nothing more happens
    w = report.CsvRowWriter(tmp_path / "t.csv", ["a"])
    w.write([1])
    real_file = w._file

    class _FailingClose:
        def close(self):
            real_file.close()
            raise OSError("disk full")

    w._file = _FailingClose()
    with pytest.raises(OSError, match="disk full"):
        w.close(True)
    assert list(tmp_path.iterdir()) == []


def _video_levels(path):
    """The mean grey level of each frame of a video, in order."""
    cap = cv2.VideoCapture(str(path))
    levels = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        levels.append(float(f.mean()))
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    return levels, fps


def _grey(level):
    return np.full((16, 16, 3), level, np.uint8)


def test_stamped_frames_are_placed_on_the_video_clock(tmp_path):
    """At 10 fps, stamps 0, 0.1, 0.32, 0.41 belong at frames 0, 1, 3 and 4:
    frame 1 is repeated once to fill frame 2's place (a frame the input
    dropped), so that the video lasts as long as the frames took. A frame
    early for its place (0.43, at 4.3 → 4, where frame 4 already is) is
    written next, never dropped, and an unstamped frame follows it."""
    video = AtomicVideoWriter(tmp_path / "v.avi", 10.0, (16, 16))
    for level, stamp in [(0, 100.0), (60, 100.1), (120, 100.32), (180, 100.41), (240, 100.43), (30, None)]:
        video.write(_grey(level), stamp)
    assert (video.frames, video.repeats) == (7, 1)
    video.close(True)
    levels, fps = _video_levels(tmp_path / "v.avi")
    assert fps == pytest.approx(10.0)
    np.testing.assert_allclose(levels, [0, 60, 60, 120, 180, 240, 30], atol=4)


def test_a_gap_longer_than_the_hold_is_cut_and_later_frames_keep_their_places(tmp_path, monkeypatch):
    monkeypatch.setattr(AtomicVideoWriter, "MAX_HOLD_S", 0.5)
    video = AtomicVideoWriter(tmp_path / "v.avi", 10.0, (16, 16))
    # 100 s of silence after the first frame: 5 repeats (0.5 s), the rest cut;
    # the frame 0.2 s after the second then lands 2 frames after it.
    for level, stamp in [(0, 0.0), (100, 100.0), (200, 100.2)]:
        video.write(_grey(level), stamp)
    video.close(True)
    levels, _ = _video_levels(tmp_path / "v.avi")
    np.testing.assert_allclose(levels, [0] * 6 + [100, 100, 200], atol=4)


def test_stamps_that_go_back_or_are_not_finite_write_the_frame_next(tmp_path):
    video = AtomicVideoWriter(tmp_path / "v.avi", 10.0, (16, 16))
    for level, stamp in [(0, 5.0), (100, 4.0), (200, float("nan")), (250, 5.25)]:
        video.write(_grey(level), stamp)
    # 5.25 s belongs at frame 2 or 3 (2.5 rounds to even); 3 frames are already there.
    assert (video.frames, video.repeats) == (4, 0)
    video.close(True)


@pytest.mark.parametrize("fps", [0.0, -5.0, float("nan"), float("inf")])
def test_the_video_writer_refuses_a_rate_that_is_not_positive_and_finite(tmp_path, fps):
    with pytest.raises(ValueError, match="fps: expected a finite number > 0"):
        AtomicVideoWriter(tmp_path / "v.avi", fps, (16, 16))
    assert list(tmp_path.iterdir()) == []


def test_a_clock_that_steps_back_further_than_the_hold_starts_the_video_clock_anew(tmp_path):
    """At 10 fps: two frames at 1000.0 and 1000.1 s, then the camera's clock
    steps back 1000 s (a driver restarted, the system clock corrected) and
    frames come at 0.0, 0.1, 0.3 and 0.4 s, the one at 0.2 s dropped. The
    frame at 0.0 is written next (place 2), and the clock starts from it, as
    it does after a forward gap longer than the hold: 0.1 s at place 3, the
    dropped frame's place 4 filled by repeating it, 0.3 s at 5, 0.4 s at 6.
    (Without that, every frame of the next 1000 s counted as early, and no
    dropped frame was filled.)"""
    video = AtomicVideoWriter(tmp_path / "v.avi", 10.0, (16, 16))
    for level, stamp in [(0, 1000.0), (40, 1000.1), (80, 0.0), (120, 0.1), (160, 0.3), (200, 0.4)]:
        video.write(_grey(level), stamp)
    assert (video.frames, video.repeats) == (7, 1)
    video.close(True)
    levels, _ = _video_levels(tmp_path / "v.avi")
    np.testing.assert_allclose(levels, [0, 40, 80, 120, 120, 160, 200], atol=4)


def test_stamps_too_far_apart_for_a_frame_count_write_the_frame_next(tmp_path):
    """Finite stamps whose distance in frames overflows a float (1e308 s
    after 0 at 10 fps is 1e309 frames) are written next, the clock starting
    anew at each of them: no OverflowError from the writer thread ending the
    run. Back at 0.0 s (places 0-3 taken), 0.3 s belongs 3 places later, so
    the frame at 0.0 fills the 2 between."""
    video = AtomicVideoWriter(tmp_path / "v.avi", 10.0, (16, 16))
    for level, stamp in [(0, 0.0), (100, 1e308), (200, -1e308), (250, 0.0), (150, 0.3)]:
        video.write(_grey(level), stamp)
    assert (video.frames, video.repeats) == (7, 2)
    video.close(True)
    levels, _ = _video_levels(tmp_path / "v.avi")
    np.testing.assert_allclose(levels, [0, 100, 200, 250, 250, 250, 150], atol=4)
