"""What the process-wide caches keep between calls follows the frames
processed: after one large frame, small ones do not keep its memory."""

import numpy as np

import travrs


def _image(h, w, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_slic_buffers_follow_the_frame_size():
    travrs.release_memory()
    big, small = _image(1200, 1600), _image(120, 160)
    travrs.slic(big, n_segments=50)
    after_big = travrs.memory_info()["buffer_bytes"]
    assert after_big >= 3 * 1200 * 1600 * 4  # the big frame's Lab planes are kept for the next one
    for _ in range(12):
        travrs.slic(small, n_segments=50)
    held = travrs.memory_info()["buffer_bytes"]
    # Six planes of 121×160 values (at most twice that), not the big frame's 23 MB.
    assert 0 < held <= 2 * 6 * 121 * 160 * 4, held
    travrs.release_memory()
    assert travrs.memory_info()["buffer_bytes"] == 0


def test_felzenszwalb_segmenters_follow_the_frame_size():
    travrs.release_memory()
    travrs.felzenszwalb(_image(600, 800))
    assert travrs.memory_info()["felzenszwalb_pixels"] == 600 * 800
    small = _image(60, 80)
    for _ in range(40):
        travrs.felzenszwalb(small)
    info = travrs.memory_info()
    assert info["felzenszwalb_segmenters"] == 1 and info["felzenszwalb_pixels"] == 60 * 80, info
    travrs.release_memory()
    assert travrs.memory_info()["felzenszwalb_segmenters"] == 0
