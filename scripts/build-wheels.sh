#!/usr/bin/env bash
# Builds the release wheels: one abi3 wheel (any CPython >= 3.9) per
# architecture, x86-64 and aarch64 (Jetson, Raspberry Pi 4/5, Graviton),
# linked by zig against glibc 2.17 (manylinux2014), so that they install on
# any glibc from 2.17 on with Python >= 3.9 (Ubuntu 22.04 and JetPack 6 as
# they come; Ubuntu 20.04 and JetPack 5 with apt's python3.9). A wheel
# built by plain `maturin build` requires the build machine's glibc (2.34 or
# later on current distributions), which rules out Ubuntu 20.04 and JetPack 5.
#
# Usage: scripts/build-wheels.sh [OUT_DIR]  (default dist/)
# Needs rustup (for the aarch64 standard library) and Python; maturin and
# zig come from PyPI into a private venv. No Docker.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
out=${1:-dist}
py=${PYTHON:-python3}
venv="$root/target/wheel-venv"
[ -x "$venv/bin/maturin" ] || {
  "$py" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --upgrade pip "maturin>=1.7,<2" "ziglang>=0.13,<0.14"
}
rustup target add aarch64-unknown-linux-gnu >/dev/null
for target in x86_64-unknown-linux-gnu aarch64-unknown-linux-gnu; do
  echo "== $target"
  PATH="$venv/bin:$PATH" "$venv/bin/maturin" build --release --quiet --zig --compatibility manylinux2014 \
    --target "$target" --out "$out"
done
ls -l "$out"/travrs-*manylinux_2_17*.whl
