"""Shared fixtures: the labelled data folder and small generated images."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def data_dir() -> Path | None:
    """The evaluation data: $TRAVRS_DATA, else ../shared/data beside the checkout."""
    env = os.environ.get("TRAVRS_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(ROOT.parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of the labelled data; skips the test when it is absent."""
    d = data_dir()
    if d is None:
        pytest.skip("evaluation data not found: set TRAVRS_DATA or place it at ../shared/data")
    return d


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
