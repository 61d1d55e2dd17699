#!/usr/bin/env bash
# Runs the whole test suite (under 15 minutes on 2 cores). The oracle tests read ../shared/oracle
# (beside the checkout) or $MMGRASP_ORACLE_DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --locked "$@"
