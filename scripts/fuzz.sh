#!/usr/bin/env bash
# Builds the libFuzzer targets with clang + ASan/UBSan into build-fuzz/ and runs each for
# SECONDS (default 600) on its seed corpus in fuzz/corpus/<target>/. New inputs that grow
# coverage go to build-fuzz/corpus/<target>/ (merge the useful ones back by hand); a crash
# leaves its input in build-fuzz/ and makes this script fail.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-600}
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo -DVLAF_FUZZ=ON \
  -DBUILD_TESTING=OFF -DVLAF_BUILD_BENCH=OFF >/dev/null
cmake --build build-fuzz -j "$(nproc)" --target tfrecord_fuzz example_fuzz parquet_fuzz zarr_fuzz >/dev/null
for target in tfrecord_fuzz example_fuzz parquet_fuzz zarr_fuzz; do
  mkdir -p "build-fuzz/corpus/$target"
  echo "== $target for ${seconds}s" >&2
  log="build-fuzz/$target.log"
  if ! (cd build-fuzz && "./fuzz/$target" -max_total_time="$seconds" -timeout=10 \
          -rss_limit_mb=4096 -print_final_stats=1 "corpus/$target" "../fuzz/corpus/$target") \
          >"$log" 2>&1; then
    tail -40 "$log" >&2
    echo "fuzz: $target failed; the crashing input is in build-fuzz/" >&2
    exit 1
  fi
  grep -E "^stat::(number_of_executed_units|peak_rss_mb)|^Done" "$log" >&2 || true
done
