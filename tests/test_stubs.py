"""The hand-written stub python/travrs/_core.pyi matches the compiled module."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_stub_matches_compiled_module():
    pytest.importorskip("mypy")
    r = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "travrs._core", "--ignore-missing-stub"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
