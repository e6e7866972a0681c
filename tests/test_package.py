"""The installed package: import, version, thread control."""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

import pytest

import travrs


def test_version_is_a_string():
    assert isinstance(travrs.__version__, str) and travrs.__version__.count(".") == 2


def test_set_num_threads_round_trip():
    try:
        travrs.set_num_threads(1)
        assert travrs.get_num_threads() == 1
        travrs.set_num_threads(2)
        assert travrs.get_num_threads() == 2
    finally:
        travrs.set_num_threads(0)
    assert travrs.get_num_threads() >= 1


_SAME_POOL_CHILD = r"""
import sys, time
from pathlib import Path
import travrs

def pool_threads(until):
    # ids of the travrs-N threads, once until(ids) holds (a thread names itself when it starts)
    deadline = time.monotonic() + 10
    while True:
        ids = set()
        for t in Path("/proc/self/task").iterdir():
            try:
                if (t / "comm").read_text().startswith("travrs-"):
                    ids.add(t.name)
            except OSError:  # it has just exited
                pass
        if until(ids) or time.monotonic() > deadline:
            return ids
        time.sleep(0.01)

travrs.set_num_threads(3)
assert travrs.get_num_threads() == 3
first = pool_threads(lambda ids: len(ids) >= 3)
assert len(first) == 3, first
travrs.set_num_threads(3)
assert travrs.get_num_threads() == 3  # runs on the pool in force: a new pool's thread would be named by now
assert pool_threads(lambda ids: True) == first, "a new pool was started"
travrs.set_num_threads(2)  # a new count does start a new pool
assert travrs.get_num_threads() == 2
assert pool_threads(lambda ids: bool(ids - first)) - first
print("ok")
"""


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux's /proc to list threads")
def test_setting_the_same_thread_count_keeps_the_pool():
    """A loop that calls set_num_threads every frame does not start threads
    every frame: the pool already in force is kept. In a fresh process, so
    that no earlier test's pool is still winding down its threads."""
    import subprocess

    r = subprocess.run([sys.executable, "-c", _SAME_POOL_CHILD], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def _glibc_versions(path: Path) -> set:
    """The glibc symbol versions an ELF file asks for (``GLIBC_2.N`` strings
    of its dynamic string table), as (2, N) tuples."""
    return {(2, int(m)) for m in re.findall(rb"GLIBC_2\.(\d+)", path.read_bytes())}


def test_glibc_version_scan_hand_worked(tmp_path):
    blob = tmp_path / "blob"
    blob.write_bytes(b"\0GLIBC_2.2.5\0libc.so.6\0GLIBC_2.17\0GLIBC_2.14\0GLIBC_PRIVATE\0")
    assert _glibc_versions(blob) == {(2, 2), (2, 17), (2, 14)}


@pytest.mark.skipif(not os.environ.get("TRAVRS_WHEEL"), reason="tests the built wheel (scripts/test.sh sets TRAVRS_WHEEL)")
def test_installed_wheel_is_manylinux2014():
    """The wheel scripts/test.sh built and installed runs on glibc 2.17
    (manylinux2014): its tag says so, and the extension module
    installed from it asks for no newer glibc symbol."""
    wheel = Path(os.environ["TRAVRS_WHEEL"]).name
    assert "abi3" in wheel and "manylinux_2_17" in wheel, wheel
    ext = Path(travrs._core.__file__)
    assert "site-packages" in ext.parts, f"travrs imported from {ext}, not from the installed wheel"
    if sys.platform.startswith("linux"):
        versions = _glibc_versions(ext)
        assert versions, f"no glibc symbol versions found in {ext}"
        assert max(versions) <= (2, 17), f"{ext.name} needs glibc {max(versions)}"


@pytest.mark.skipif(not os.environ.get("TRAVRS_WHEEL"), reason="tests the built wheel (scripts/test.sh sets TRAVRS_WHEEL)")
def test_the_wheel_carries_the_licence_texts():
    """The wheel declares ``MIT OR Apache-2.0``; MIT's terms require the
    notice to travel with every copy, so both texts are in the wheel's
    metadata, as the repository has them."""
    import zipfile

    root = Path(__file__).resolve().parent.parent
    with zipfile.ZipFile(os.environ["TRAVRS_WHEEL"]) as z:
        names = z.namelist()
        for lic in ("LICENSE-MIT", "LICENSE-APACHE"):
            (name,) = [n for n in names if n.endswith(".dist-info/licenses/" + lic)]
            assert z.read(name) == (root / lic).read_bytes()
        meta = z.read(next(n for n in names if n.endswith(".dist-info/METADATA"))).decode()
    assert "License: MIT OR Apache-2.0" in meta and "License-File: LICENSE-MIT" in meta


def test_the_package_type_checks():
    """``mypy`` finds no error in the package's source, with the settings of
    pyproject.toml (``[tool.mypy]``: the optional modules without types).
    Runs on the source tree, python/travrs, from the repository root, also
    where the tests run against an installed wheel."""
    import importlib.util
    import subprocess

    if importlib.util.find_spec("mypy") is None:
        pytest.skip("mypy is not installed (it is in the 'test' extra)")
    root = Path(__file__).resolve().parent.parent
    if not (root / "python" / "travrs" / "__init__.py").is_file() or not (root / "pyproject.toml").is_file():
        pytest.skip(f"the source tree (python/travrs, pyproject.toml) is not at {root}")
    r = subprocess.run(
        [sys.executable, "-m", "mypy", "--config-file", "pyproject.toml", "python/travrs"],
        cwd=root, capture_output=True, text=True, timeout=600,
    )
    assert r.returncode == 0 and "Success" in r.stdout, r.stdout + r.stderr
