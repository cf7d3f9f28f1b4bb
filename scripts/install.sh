#!/usr/bin/env bash
# Create ./.venv and install fxdelay with its dev and ray extras, from nothing (CI runs the
# Ray sweep test, so it needs Ray).
# torch goes first and pinned: 2.13.0 is the CPU build this machine carries; anything
# that asks for plain `torch` first would pull a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
. .venv/bin/activate
python -m pip install --quiet --upgrade pip
python -m pip install --quiet "torch==2.13.0"
python -m pip install --quiet -e ".[dev,ray]"
python -c "import fxdelay, torch, xgboost, sklearn, gymnasium, mujoco, stable_baselines3; print('fxdelay', fxdelay.__version__, 'installed; torch', torch.__version__)"
