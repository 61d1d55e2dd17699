#!/usr/bin/env bash
# The Python package's tests: builds the extension into a throwaway virtualenv (target/pyvenv) with
# maturin, then runs pytest on python/tests. They compare with the `mmgrasp` binary of the test
# profile (target/debug/mmgrasp, which `cargo test` builds; built here when missing).
# Registry packages only (PyPI: maturin, numpy, pytest).
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/pyvenv
if [ ! -x "$venv/bin/pytest" ] || [ ! -x "$venv/bin/maturin" ]; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --disable-pip-version-check "maturin==1.16.0" "numpy>=1.21" "pytest>=7"
fi
export VIRTUAL_ENV="$PWD/$venv" PATH="$PWD/$venv/bin:$PATH"
# The dev profile has the test profile's settings (Cargo.toml), so this reuses what `cargo test` built.
# (Not `--profile test`: cargo builds a test harness under that name, not the extension.)
(cd python && maturin develop --locked -q)
[ -x target/debug/mmgrasp ] || cargo build --locked --profile test --bin mmgrasp
python -m pytest -q python/tests "$@"
