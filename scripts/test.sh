#!/usr/bin/env bash
# Runs every test of the project from a clean state:
#   1. the Rust core's unit tests (cargo test);
#   2. builds the abi3 wheel with maturin, linked by zig against glibc 2.17
#      (manylinux2014: the wheel a user gets, installable on any glibc from
#      2.17 on with Python >= 3.9), see scripts/build-wheels.sh;
#   3. installs that wheel, with the test extras, into a fresh virtual
#      environment whose PATH has no Rust toolchain, and runs pytest there;
#   4. does the same with the oldest supported dependencies
#      (scripts/oldest-deps.txt: OpenCV 4.5, NumPy 1.23).
# Usage: scripts/test.sh [extra pytest arguments]
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
py=${PYTHON:-python3}

echo "== cargo test (trav-core)"
cargo test --quiet

echo "== building the wheel"
rm -rf dist .venv-test
"$py" -m venv .venv-test
.venv-test/bin/python -m pip install --quiet --upgrade pip "maturin>=1.7,<2" "ziglang>=0.13,<0.14"
PATH="$root/.venv-test/bin:$PATH" .venv-test/bin/maturin build --release --quiet --zig --compatibility manylinux2014 --out dist
wheel=$(ls dist/travrs-*.whl)
case "$wheel" in
  *abi3*manylinux_2_17*) echo "   $wheel" ;;
  *) echo "expected an abi3 manylinux_2_17 wheel, got $wheel" >&2; exit 1 ;;
esac

echo "== installing the wheel into a fresh venv without Rust on PATH"
rm -rf .venv-test
"$py" -m venv .venv-test
env PATH="$root/.venv-test/bin:/usr/local/bin:/usr/bin:/bin" CARGO=/nonexistent \
  .venv-test/bin/python -m pip install --quiet "${wheel}[test]"

echo "== pytest"
cd "$root"
TRAVRS_WHEEL="$wheel" .venv-test/bin/python -m pytest -q "$@"

echo "== pytest with the oldest supported dependencies (scripts/oldest-deps.txt)"
rm -rf .venv-oldest
"$py" -m venv .venv-oldest
env PATH="$root/.venv-oldest/bin:/usr/local/bin:/usr/bin:/bin" CARGO=/nonexistent \
  .venv-oldest/bin/python -m pip install --quiet -c scripts/oldest-deps.txt "${wheel}[test]"
.venv-oldest/bin/python -c "import cv2, numpy; print('   OpenCV', cv2.__version__, '/ NumPy', numpy.__version__)"
TRAVRS_WHEEL="$wheel" .venv-oldest/bin/python -m pytest -q -p no:cacheprovider "$@"
