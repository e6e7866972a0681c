"""An image too large for the memory available raises MemoryError; the
process survives.

Rust's allocator aborts the process when memory is refused ("memory
allocation of N bytes failed", SIGABRT); the kernels allocate their
image-sized buffers fallibly instead (trav_core::fallible) and the error
becomes a MemoryError naming the buffer and its size.

Each case runs in a child interpreter whose address space is capped with
``RLIMIT_AS`` just above what it already uses once Python, NumPy and travrs
are imported and the input exists. The cap is computed, not guessed: the
child measures the kernel's need per pixel on a smaller frame (peak
resident memory, or the peak address space where the peak cannot be reset)
and allows one eighth of what the large frame needs, so that the kernel's
buffers cannot all be allocated but the interpreter can raise and print.
Afterwards the cap is lifted and the same kernel (for the generative model,
the same segmenter) must work on a small frame.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import textwrap

import pytest

resource = pytest.importorskip("resource", reason="RLIMIT_AS needs the POSIX resource module")

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or not hasattr(resource, "RLIMIT_AS"),
    reason="the child measures its memory in /proc/self/status and caps it with RLIMIT_AS (Linux only)",
)

#: The large frame: 6000×6000×3 uint8 (108 MB), which the kernels need
#: gigabytes for (40 to 120 bytes a pixel).
SIDE = 6000
#: The frame the need is measured on (a second or less per kernel).
PROBE_SIDE = 1500
#: Share of the large frame's measured need left free under the cap.
HEADROOM_SHARE = 1 / 8

CHILD = textwrap.dedent(
    """
    import json, resource, sys
    import numpy as np
    import travrs

    kind, side, probe_side, share = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])

    def status(key):
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) * 1024
        raise KeyError(key)

    def frame(n):
        # A textured frame, built in place (no temporaries of its size).
        img = np.empty((n, n, 3), np.uint8)
        img[...] = ((np.arange(n, dtype=np.uint32) * 2654435761) >> 13).astype(np.uint8)[None, :, None]
        img[:, :, 1] ^= (np.arange(n, dtype=np.uint32) * 37).astype(np.uint8)[:, None]
        return img

    def labels(n):
        lab = np.empty((n, n), np.int32)
        lab[...] = (np.arange(n, dtype=np.int32)[:, None] // 40) * 1000 + np.arange(n, dtype=np.int32)[None, :] // 40
        return lab

    segmenter = travrs.GenerativeSegmenter()

    def run(img, lab):
        if kind == "felzenszwalb":
            return travrs.felzenszwalb(img).shape
        elif kind == "slic":
            return travrs.slic(img).shape
        elif kind == "generative":
            return segmenter.segment(img).mask.shape
        elif kind == "generative_labels":
            return segmenter.segment(img, labels=lab).mask.shape
        raise ValueError(kind)

    with_labels = kind == "generative_labels"
    # Start the thread pool and warm the code paths, so that none of that
    # is left for after the cap.
    travrs.get_num_threads()
    run(frame(64), labels(64) if with_labels else None)

    # The need per pixel, measured on a smaller frame: the rise of the peak
    # resident memory (reset first), else of the peak address space.
    img, lab = frame(probe_side), (labels(probe_side) if with_labels else None)
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        key, base = "VmHWM", status("VmRSS")
    except OSError:
        key, base = "VmPeak", status("VmSize")
    run(img, lab)
    per_pixel = (status(key) - base) / probe_side**2
    del img, lab

    img, lab = frame(side), (labels(side) if with_labels else None)
    need = per_pixel * side * side
    used = status("VmSize")
    limit = int(used + share * need)
    report = {"measured_by": key, "per_pixel": per_pixel, "need": need, "used": used, "limit": limit}
    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        run(img, lab)
    except MemoryError as e:
        report["error"] = str(e)
    else:
        report["error"] = None
    # With the memory back, the same kernel (the same segmenter) works.
    resource.setrlimit(resource.RLIMIT_AS, (hard, hard))
    del img, lab
    report["after"] = run(frame(256), labels(256) if with_labels else None)
    print(json.dumps(report))
    """
)


def run_capped(kind: str) -> dict:
    """Runs `kind` on the large frame in a capped child; returns its report."""
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, kind, str(SIDE), str(PROBE_SIDE), str(HEADROOM_SHARE)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    # An abort is a negative return code (-6, SIGABRT) with "memory
    # allocation of N bytes failed" on stderr.
    assert proc.returncode == 0, (
        f"{kind}: the child ended with {proc.returncode} instead of raising MemoryError\n"
        f"stdout: {proc.stdout[-2000:]}\nstderr: {proc.stderr[-2000:]}"
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    # The need was measured, and the cap leaves less than it.
    assert report["per_pixel"] > 8, report
    assert report["limit"] - report["used"] < report["need"], report
    assert report["error"] is not None, f"{kind}: no MemoryError under the cap: {report}"
    assert report["after"] == [256, 256], report
    return report


#: The message: "<what>: out of memory: could not allocate N bytes (…)".
MESSAGE = re.compile(r"^(?P<what>.+): out of memory: could not allocate (?P<bytes>\d+) bytes \(")


@pytest.mark.parametrize(
    "kind, names",
    [
        ("felzenszwalb", ("felzenszwalb",)),
        ("slic", ("slic", "Lab planes")),
        ("generative", ("felzenszwalb",)),
        ("generative_labels", ("descriptors", "histograms")),
    ],
)
def test_a_frame_too_large_for_the_memory_raises_memory_error(kind, names):
    # The child exits normally (an abort would be SIGABRT), having caught
    # MemoryError, and its kernel works again once memory is back.
    report = run_capped(kind)
    msg = report["error"]
    m = MESSAGE.match(msg)
    assert m, f"{kind}: {msg!r}"
    # It names what was being allocated, and the size is one of the
    # frame's buffers (a megabyte or more), not some small allocation.
    assert any(n in m["what"] for n in names), msg
    assert int(m["bytes"]) >= 1 << 20, msg

