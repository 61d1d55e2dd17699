#!/usr/bin/env bash
# Bounded fuzzing of the file parsers (docs/inputs.md): each target for $1 seconds (default 60),
# seeded with tests/corpus; crashes land in fuzz/artifacts/<target>/ and become corpus cases.
set -euo pipefail
cd "$(dirname "$0")"
secs=${1:-60}
for t in cloud png text_formats npy; do
  seed=../tests/corpus/$t
  case $t in
    text_formats) seeds="../tests/corpus/camera ../tests/corpus/sdf ../tests/corpus/xml" ;;
    npy) seeds="../tests/corpus/cloud" ;;
    *) seeds=$seed ;;
  esac
  mkdir -p corpus/$t
  echo "fuzz: $t for ${secs} s"
  # shellcheck disable=SC2086
  cargo +nightly fuzz run "$t" corpus/$t $seeds -- -max_total_time="$secs" -rss_limit_mb=2048 -max_len=262144 -print_final_stats=1 2>&1 \
    | grep -E "^(stat::number_of_executed_units|stat::peak_rss_mb|==[0-9]+==|SUMMARY|Done)" || true
done
if find artifacts -type f 2>/dev/null | grep -q .; then find artifacts -type f; else echo "fuzz: no crashes"; fi
