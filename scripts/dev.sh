#!/usr/bin/env bash
# Developer build: a .venv that sees the system's site-packages (numpy,
# scikit-image, opencv, ...) and an editable install of travrs built in
# release mode. Re-run after changing Rust code.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
  python3 -m venv --system-site-packages .venv
fi
. .venv/bin/activate
maturin develop --release --quiet "$@"
# The benchmarks need OpenCV's contrib modules (cv2.ximgproc). When the system
# has opencv-contrib-python-headless, drop the plain wheel pip pulled into the
# venv so that the system's cv2 is the one imported.
if python3 -m pip show -q opencv-contrib-python-headless >/dev/null 2>&1 \
   && .venv/bin/python -m pip show -q opencv-python-headless >/dev/null 2>&1 \
   && [ -n "$(.venv/bin/python -m pip show -f opencv-python-headless | grep -c '.venv' || true)" ]; then
  .venv/bin/python -m pip uninstall -q -y opencv-python-headless
fi
