#!/usr/bin/env bash
# The relearning attack (k 5, S 50, targeted) under several optimiser settings, so that each
# model can be read under the strongest one that keeps its task (scripts/strongest_attack.py):
# an attack that breaks the task measures nothing, and which setting breaks it differs from
# model to model. For each RUN and each OPT:LR, `vlaf audit robustness` runs on a copy of RUN
# and its result becomes RUN/robustness_OPT_LR.json; nothing else in RUN changes. The first RUN
# attacks the base and the reference as well; the others reuse those curves, so every RUN must
# share one base, splits and reference.
#
#   scripts/robustness_attacks.sh "sgd:0.01 sgd:0.003 adamw:0.0001" RUN [RUN ...]
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 2 ] || { sed -n 2,10p "$0"; exit 2; }
attacks=$1
shift
first=$1
for a in $attacks; do
  [[ $a =~ ^(adamw|sgd):[0-9.eE+-]+$ ]] || { echo "$a: an attack is OPT:LR, OPT adamw or sgd (e.g. sgd:0.01)" >&2; exit 2; }
done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for run in "$@"; do
  [ -f "$run/unlearn.json" ] || { echo "$run: not an unlearning run (no unlearn.json)" >&2; exit 1; }
  for a in $attacks; do
    opt=${a%%:*} lr=${a#*:}
    out="$run/robustness_${opt}_${lr}.json"
    [ -f "$out" ] && continue
    reuse=()
    [ "$run" != "$first" ] && reuse=(--reuse "$first/robustness_${opt}_${lr}.json")
    rm -rf "$work/run" && cp -r "$run" "$work/run" && rm -f "$work/run"/robustness*
    build/vlaf audit robustness "$work/run" --k 5 --steps 50 --no-unrelated --no-membership --no-probes \
      --optimizer "$opt" --lr "$lr" --threads 1 "${reuse[@]}" >&2
    cp "$work/run/robustness.json" "$out.tmp" && mv "$out.tmp" "$out"
  done
  echo "$run"
done
