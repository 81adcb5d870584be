#!/usr/bin/env bash
# The relearning attack (k 5, S 50, targeted) under several optimiser settings, so that each
# model can be read under the strongest one that keeps its task (scripts/strongest_attack.py):
# an attack that breaks the task measures nothing, and which setting breaks it differs from
# model to model. For each RUN and each OPT:LR, `vlaf audit robustness` writes
# RUN/robustness_OPT_LR.json (RUN/robustness.json and .html, the run's own audit, are put back).
# The first RUN attacks the base and the reference as well; the others reuse those curves, so
# every RUN must share one base, splits and reference.
#
#   scripts/robustness_attacks.sh "adamw:0.001 adamw:0.0001 sgd:0.01" RUN [RUN ...]
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] || { sed -n 2,10p "$0"; exit 2; }
attacks=$1
shift
first=$1
for run in "$@"; do
  [ -f "$run/unlearn.json" ] || { echo "$run: not an unlearning run (no unlearn.json)" >&2; exit 1; }
  saved=$(mktemp -d)
  for f in robustness.json robustness.html; do [ -f "$run/$f" ] && cp "$run/$f" "$saved/"; done
  for a in $attacks; do
    opt=${a%%:*} lr=${a#*:}
    out="$run/robustness_${opt}_${lr}.json"
    [ -f "$out" ] && continue
    reuse=()
    [ "$run" != "$first" ] && reuse=(--reuse "$first/robustness_${opt}_${lr}.json")
    build/vlaf audit robustness "$run" --k 5 --steps 50 --no-unrelated --no-membership --no-probes \
      --optimizer "$opt" --lr "$lr" --threads 1 "${reuse[@]}" >&2
    mv "$run/robustness.json" "$out.tmp" && mv "$out.tmp" "$out"
  done
  for f in robustness.json robustness.html; do
    if [ -f "$saved/$f" ]; then mv "$saved/$f" "$run/$f"; else rm -f "$run/$f"; fi
  done
  rmdir "$saved"
  echo "$run"
done
