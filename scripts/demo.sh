#!/usr/bin/env bash
# Sets up mmgrasp on a fresh machine and runs the main job on its built-in default.
# The built-in geometric model on a synthetic scene, then an instruction grounded by the built-in
# semantic branch (its pre-trained encoders are fetched by scripts/setup.sh first).
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v cargo >/dev/null 2>&1; then
  echo "mmgrasp needs a Rust toolchain (cargo); install it with rustup first" >&2
  exit 1
fi
bash scripts/setup.sh
cargo run --release --locked -p mmgrasp -- demo "$@"
