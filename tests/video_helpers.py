"""Reading back the overlay videos the command line writes, and where their
frames belong (tests/test_live_input.py, tests/test_cli.py)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import List, Sequence, Tuple

import cv2


def read_video(path: Path) -> Tuple[int, float]:
    """(frames, fps) of a video as OpenCV reads it back."""
    cap = cv2.VideoCapture(str(path))
    count = 0
    while cap.read()[0]:
        count += 1
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    return count, fps


def timing_stamps(path: Path) -> List[float]:
    """The ``stamp`` column of a run's ``timings.csv``."""
    with open(path) as fh:
        return [float(r["stamp"]) for r in csv.DictReader(fh)]


def placed_frames(stamps: Sequence[float], fps: float) -> int:
    """The length of a video whose frames are placed by their stamps at
    ``fps``: frame i at round((stamp_i - stamp_0)·fps), the frame before it
    repeated to fill a gap, an early frame written next (gaps here stay far
    below the writer's 10 s hold)."""
    n = 0
    for s in stamps:
        n = max(n, int(round((s - stamps[0]) * fps))) + 1
    return n
