#!/usr/bin/env bash
# Runs trav-core's tests (unit, integration, doc) for aarch64 under qemu's
# user-mode emulation: the portable code paths that Jetsons and other ARM
# boards run, checked against the same references as on x86-64.
#
# Needs (Debian/Ubuntu): apt install gcc-aarch64-linux-gnu qemu-user
# and rustup's aarch64 standard library (added here). Not part of
# scripts/test.sh, which needs no system packages.
set -euo pipefail
cd "$(dirname "$0")/.."
for tool in aarch64-linux-gnu-gcc qemu-aarch64; do
  command -v "$tool" >/dev/null || { echo "$tool not found: apt install gcc-aarch64-linux-gnu qemu-user" >&2; exit 2; }
done
rustup target add aarch64-unknown-linux-gnu >/dev/null
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_LINKER=aarch64-linux-gnu-gcc
export CARGO_TARGET_AARCH64_UNKNOWN_LINUX_GNU_RUNNER="qemu-aarch64 -L /usr/aarch64-linux-gnu"
cargo test --release --quiet --target aarch64-unknown-linux-gnu -p trav-core "$@"
