#!/usr/bin/env bash
# The differential test of `mmgrasp eval` against graspnetAPI 1.2.11, end to end:
#
#   bash scripts/reference/differential.sh [ANALYTIC_FRAMES] [OUT] [BENCH]
#
# Installs the official tool into a throwaway venv (OUT/venv; the recipe of
# ../shared/specs/graspnet-ap.md, ~3 min), writes ANALYTIC_FRAMES (default 200) random frames of
# analytic objects plus 60 frames of the synthetic benchmark at BENCH (default ../data/bench, skipped
# when absent), ~110 boundary-aimed grasps each, scores every grasp with both tools and prints every
# disagreement with its cause (OUT/report.json). Exit status 1 when any grasp or frame differs.
# The official scoring is the slow part (~40 min for 260 frames on 2 cores, plus ~20 min for the
# reseed pass); it resumes where it stopped and runs on two processes (SHARDS=N to change).
set -euo pipefail
cd "$(dirname "$0")/../.."
frames=${1:-200}
out=${2:-../data/differential}
bench=${3:-../data/bench}
shards=${SHARDS:-2}
py=$out/venv/bin/python
mkdir -p "$out"
if ! "$py" -c "import graspnetAPI, grasp_nms" 2>/dev/null; then
  python_bin=$(command -v python3.10 || true)
  if [ -z "$python_bin" ] && command -v pyenv >/dev/null; then
    python_bin=$(PYENV_VERSION=$(pyenv versions --bare | grep '^3\.10' | tail -1) pyenv which python3.10)
  fi
  "${python_bin:-python3}" -m venv "$out/venv"
  "$py" -m pip install -q --upgrade pip wheel setuptools
  "$py" -m pip install -q numpy==1.23.5 scipy transforms3d==0.3.1 trimesh tqdm Pillow \
    opencv-python-headless matplotlib scikit-image scikit-learn cvxopt dill h5py cython autolab_core pywavefront
  if command -v apt-get >/dev/null && ! ldconfig -p | grep -q libusb-1.0; then
    apt-get install -y libusb-1.0-0 >/dev/null
  fi
  "$py" -m pip install -q open3d==0.20.0
  "$py" -m pip download -q --no-deps grasp_nms==1.0.2 graspnetapi==1.2.11 -d "$out/sdist"
  "$py" -m pip install -q --no-build-isolation "$out"/sdist/grasp_nms-1.0.2.tar.gz
  "$py" -m pip install -q --no-deps "$out"/sdist/graspnet*API-1.2.11.tar.gz
fi
cargo build --release --locked -p mmgrasp
bin=target/release/mmgrasp
harness=scripts/reference/differential.py
if [ ! -f "$out/make.json" ]; then
  extra=()
  [ -d "$bench/scenes" ] && extra=(--bench "$bench" --bench-frames 60)
  "$py" $harness make --out "$out" --frames "$frames" "${extra[@]}"
fi
pids=()
for k in $(seq 0 $((shards - 1))); do
  "$py" $harness official --out "$out" --shard "$k" "$shards" > "$out/official-$k.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
# The grasps whose official scoring read outside an SDF grid, again with dex-net's draw seeded
# differently: those whose result does not change are compared too.
pids=()
for k in $(seq 0 $((shards - 1))); do
  "$py" $harness official --out "$out" --reseed 1 --shard "$k" "$shards" > "$out/reseed-$k.log" 2>&1 &
  pids+=($!)
done
for p in "${pids[@]}"; do wait "$p"; done
last=$(( $("$py" -c "import json; print(json.load(open('$out/make.json'))['frames'])") - 1 ))
"$bin" eval --root "$out/root" --dump "$out/dump" --scenes "0-$last" --no-cache \
  --grasps "$out/each.jsonl" --each-grasp
"$bin" eval --root "$out/root" --dump "$out/dump" --scenes "0-$last" --no-cache \
  --grasps "$out/protocol.jsonl" --json "$out/protocol.json" > /dev/null
"$py" $harness compare --out "$out"
