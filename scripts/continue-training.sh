#!/usr/bin/env bash
# Continues the long Stage-1 runs kept in the repository, so CPU hours accumulate across sessions.
#
#   bash scripts/continue-training.sh MINUTES [RUN...]     e.g. bash scripts/continue-training.sh 90
#
# RUN: folders under models/training (default: all). Needs the default benchmark at $BENCH (default
# ../data/bench beside the checkout; generated first if missing: the scenes only (6-20 min on 2
# cores) with the label cache in data/label-cache, about an hour more without; every scene is a
# pure function of the seed, so a regenerated benchmark is the same bytes). Several runs train at
# once, one core each. Each stops cleanly after MINUTES with a checkpoint in its folder; commit the
# folders afterwards. The best validated parameters are in RUN/best.safetensors.
set -euo pipefail
cd "$(dirname "$0")/.."
minutes=${1:?minutes to train}
shift
bench=${BENCH:-../data/bench}
runs=("$@")
if [ ${#runs[@]} -eq 0 ]; then
  for d in models/training/*/; do runs+=("$(basename "$d")"); done
fi
cargo build --release --locked -p mmgrasp
bin=target/release/mmgrasp
# The object labels (most of the generation time) come from the repository's label cache when
# their keys fit (the same bytes); the scenes take ~6 min.
if [ ! -f "$bench/library.json" ] || [ "$(ls "$bench/scenes" 2>/dev/null | wc -l)" -lt 190 ]; then
  "$bin" data generate --out "$bench" --label-cache data/label-cache
fi
pids=()
for r in "${runs[@]}"; do
  dir=models/training/$r
  RAYON_NUM_THREADS=1 nice "$bin" train --out "$dir" --resume --data "$bench" \
    --max-minutes "$minutes" > "$dir/session.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
for r in "${runs[@]}"; do
  echo "== $r"
  tail -n 4 "models/training/$r/session.log"
done
