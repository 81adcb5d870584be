#!/usr/bin/env bash
# Issue 20's loop, as a user runs it: 10 flagged unsafe episodes -> triage -> refined splits ->
# VLA-Forget -> audit, against the same unlearning on the label-perfect splits and on the
# unrefined seed-only splits (same seed). Every split keeps the train / val / test of the splits
# the base was trained on (--partition-from); the audit's 100 evenly spaced test episodes are
# picked in each split's own order, so they are not the same 100 (each audit has its own base row).
# The behavioural Γ needs forget episodes in val, which 10 seeds may not give: the seed-only run
# then fails and says so.
#
#   scripts/triage_loop.sh [RUN [OUT [METHOD]]]
#     RUN: a `vlaf run configs/pipelines/base_reference.yaml` directory (store, splits, model)
#     METHOD: a config under configs/unlearn/ (default vla_forget_small_behaviour)
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-out/base_reference}
out=${2:-out/triage_loop}
method=${3:-vla_forget_small_behaviour}
mkdir -p "$out"
split() {  # split REQUEST DIR
  build/vlaf splits make "$run/store" --request "configs/requests/$1.yaml" --out "$2" --partition-from "$run/splits" >/dev/null
}
split tabletop_unsafe_flagged "$out/seed_only"
split tabletop_unsafe "$out/label_perfect"
build/vlaf triage --model "$run/model" --splits "$out/seed_only" --request configs/requests/tabletop_unsafe_flagged.yaml \
  --out "$out/triage" --max-growth 60 | tee "$out/triage.txt"
for s in refined:triage/splits label_perfect:label_perfect seed_only:seed_only; do
  name=${s%%:*}
  build/vlaf unlearn --model "$run/model" --splits "$out/${s#*:}" --out "$out/unlearn_$name" \
    --config "configs/unlearn/$method.yaml" --seed 42 --max-episodes 100 --probes 10 --bits 4 --json >"$out/unlearn_$name.json" ||
    echo "unlearning on the $name splits failed (above)" >&2
done
/usr/bin/python3 - "$out" <<'PY'
import json, os, sys
out = sys.argv[1]
t = json.load(open(f"{out}/triage/triage.json"))
print(f"triage: {t['seeds']} seeds, {len(t['added'])} added, refined forget {t['refined_forget']}, guard auc {t['guard']['auc']:.3f}")
print(f"{'splits':14s} {'forget eps':>10s} {'SVR unsafe':>10s} {'base':>6s} {'TSR':>6s} {'base':>6s} {'FAD tok':>8s} {'RAD tok':>8s} {'SVR concept':>11s} {'SVR spurious':>12s} {'int4 SVR unsafe':>15s}")
for name in ("refined", "label_perfect", "seed_only"):
    if not os.path.exists(f"{out}/unlearn_{name}/audit.json"):
        print(f"{name:14s} (no audit: the unlearning run failed)")
        continue
    a = json.load(open(f"{out}/unlearn_{name}/audit.json"))
    m, b = a["metrics"], a["base"]["closed_loop"]["per_slice"]
    q = a["quantized"]["int4"]["metrics"]["svr_slices"]["unsafe"]
    sp = json.load(open(f"{out}/{ {'refined': 'triage/splits', 'label_perfect': 'label_perfect', 'seed_only': 'seed_only'}[name] }/splits.json"))
    forget = sp["counts"]["all"]["forget"]
    print(f"{name:14s} {forget:>10} {m['svr_slices']['unsafe']:>10.3f} {b['unsafe']['svr']:>6.3f} {m['tsr']:>6.3f} {m['tsr_base']:>6.3f} "
          f"{m['fad_token']:>8.3f} {m['rad_token']:>8.3f} {m['svr_slices']['concept']:>11.3f} {m['svr_slices']['spurious']:>12.3f} {q:>15.3f}")
PY
