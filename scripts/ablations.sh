#!/usr/bin/env bash
# The seed paper's ablations (Fig. 4, Table I) on the synthetic benchmark, every variant with the same
# reduced budget, each trained with several seeds and evaluated on the 90 test scenes.
#
#   bash scripts/ablations.sh BENCH OUT [EPOCHS] [SCENES] [SEEDS] [TEST_SCENES]
#   e.g. bash scripts/ablations.sh bench runs/ablations 2 0-49 "0 1"
#   VARIANTS="full no-manifold" bash scripts/ablations.sh ...   (a subset)
#   RESULTS=docs/ablations bash scripts/ablations.sh ...          (keep each run's AP there too)
#
# RESULTS (a folder in the repository) keeps, per run, its test AP (<name>.json) and its training
# log (<name>.metrics.jsonl): OUT (checkpoints, dumps) is scratch, but a run whose result is in
# RESULTS is never run again, so seeded runs accumulate across machines and sessions.
#
# Writes OUT/<variant>-s<seed>/ (checkpoints, metrics, test dump, ap.json) and prints one table row per
# run. Resumable: finished runs are skipped.
set -euo pipefail
cd "$(dirname "$0")/.."
bench=${1:?dataset root with labels}
out=${2:?output folder}
epochs=${3:-2}
scenes=${4:-0-49}
seeds=${5:-"0 1"}
test_scenes=${6:-100-189}
# MMGRASP_BIN: a fixed binary (e.g. a copy, so rebuilding the tree mid-run changes nothing).
if [ -n "${MMGRASP_BIN:-}" ]; then
  bin=$MMGRASP_BIN
else
  cargo build --release --locked -p mmgrasp
  bin=target/release/mmgrasp
fi
if [ -n "${VARIANTS:-}" ]; then
  read -r -a variants <<<"$VARIANTS"
else
  variants=(full no-shared-attention no-scene-aware no-manifold
    "lambda=0,0.05" "lambda=0.05,0" "lambda=0.1,0.05" "lambda=0.05,0.1" "lambda=0.1,0.1")
fi
mkdir -p "$out"
for v in "${variants[@]}"; do
  for s in $seeds; do
    name="${v//[=,]/_}-s$s"
    dir="$out/$name"
    kept="${RESULTS:+$RESULTS/$name.json}"
    if [ -n "$kept" ] && [ -f "$kept" ]; then
      mkdir -p "$dir"
      cp "$kept" "$dir/ap.json"
    fi
    if [ ! -f "$dir/ap.json" ]; then
      args=(--data "$bench" --scenes "$scenes" --epochs "$epochs" --seed "$s" --out "$dir")
      [ "$v" != full ] && args+=(--ablation "$v")
      "$bin" train "${args[@]}" --resume
      "$bin" detect --root "$bench" --dump "$dir/dump" --method net --model "$dir" --scenes "$test_scenes"
      "$bin" eval --root "$bench" --dump "$dir/dump" --split all --scenes "$test_scenes" --json "$dir/ap.json" >/dev/null
      if [ -n "$kept" ]; then
        mkdir -p "$RESULTS"
        cp "$dir/ap.json" "$kept"
        cp "$dir/metrics.jsonl" "$RESULTS/$name.metrics.jsonl"
      fi
    fi
    printf '%-22s ' "$name"
    jq -r '[.splits | to_entries[] | "\(.key) \(.value.ap | . * 100 | round / 100)"] | join("  ")' "$dir/ap.json"
  done
done
