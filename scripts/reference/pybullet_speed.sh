#!/usr/bin/env bash
# The physics speed benchmark beside PyBullet (issue 17): installs PyBullet 3.2.7 into a throwaway
# virtualenv (VENV, default target/pybullet-venv) and runs `mmgrasp bench --physics` with it.
#   bash scripts/reference/pybullet_speed.sh [--quick]
set -euo pipefail
cd "$(dirname "$0")/../.."
VENV=${VENV:-target/pybullet-venv}
if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet pybullet==3.2.7 numpy
fi
cargo run --release --locked -p mmgrasp --bin mmgrasp -- bench --physics --pybullet "$VENV/bin/python" "$@"
