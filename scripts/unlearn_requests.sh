#!/usr/bin/env bash
# The frozen-settings run: every method on the requests VLA-Forget was not tuned on, on the
# shipped base. Each request's splits keep the train / val / test of the splits the base was
# trained on (--partition-from), so no test episode was seen in training.
#
#   scripts/unlearn_requests.sh [RUN [OUT [SEEDS [REQUESTS [METHODS]]]]]
#     RUN: a `vlaf run configs/pipelines/base_reference.yaml` directory (store, splits, model)
#     REQUESTS: comma-separated names under configs/requests/ (default tabletop_unsafe,tabletop_spurious)
#     METHODS: comma-separated configs under configs/unlearn/ (default: the frozen VLA-Forget and
#              every baseline)
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-out/base_reference}
out=${2:-out/requests}
seeds=${3:-1}
requests=${4:-tabletop_unsafe,tabletop_spurious}
methods=${5:-vla_forget_small,ga,graddiff,npo,salun,ssd}
mkdir -p "$out"
for r in ${requests//,/ }; do
  build/vlaf splits make "$run/store" --request "configs/requests/$r.yaml" --out "$out/$r/splits" \
    --partition-from "$run/splits"
  build/bench/bench_unlearn "$run/model" "$out/$r/splits" --out "$out/$r/bench" --seeds "$seeds" \
    --methods "$methods" --max-episodes 100 --probes 10 --json >"$out/$r.json"
  echo "$out/$r.json"
done
