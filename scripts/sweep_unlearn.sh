#!/usr/bin/env bash
# The tuning sweep of VLA-Forget (and the GA baseline, with the same budget) on the small
# base policy: one request (the quickstart's "blue" splits of RUN), one seed, every config in
# configs/unlearn/sweep_small/, each audited on 100 test episodes against the retrain reference.
#
#   scripts/sweep_unlearn.sh [RUN [OUT]]    RUN: a `vlaf run configs/pipelines/base_reference.yaml` directory
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-out/base_reference}
out=${2:-out/sweep_small}
methods=$(ls configs/unlearn/sweep_small/*.yaml | xargs -n1 basename | sed 's/\.yaml$//' | paste -sd, -)
build/bench/bench_unlearn "$run/model" "$run/splits" --out "$out" --seeds 1 --methods "$methods" \
  --configs configs/unlearn/sweep_small --retrain "$run/retrain" --max-episodes 100 --probes 10 --json >"$out.json"
echo "$out.json"
