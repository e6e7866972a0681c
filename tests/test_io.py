"""travrs.io: atomic writes."""

from __future__ import annotations

import os
import stat
import sys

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
