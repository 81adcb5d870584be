#!/usr/bin/env bash
# The triage loop, as a user runs it: 10 flagged episodes of a slice -> triage -> refined splits ->
# VLA-Forget -> audit, against the same unlearning on the label-perfect splits and on the
# unrefined seed-only splits (same seed). Every split keeps the train / val / test of the splits
# the base was trained on (--partition-from); the audit's 100 evenly spaced test episodes are
# picked in each split's own order, so they are not the same 100 (each audit has its own base row);
# every test forget episode is run (--forget-episodes 0), so the planted test episodes the
# SVR is read on are the same in the refined and label-perfect rows wherever triage found them.
# The behavioural Γ needs forget episodes in val, which 10 seeds may not give: the seed-only run
# then fails and says so.
#
#   [SEEDS="42 43 44"] [SLICE=spurious TRIAGE="--method counterfactual --swap blue=red ..."] \
#     scripts/triage_loop.sh [RUN [OUT [METHOD]]]
#     RUN: a `vlaf run configs/pipelines/base_reference.yaml` directory (store, splits, model)
#     METHOD: a config under configs/unlearn/ (default vla_forget_small_behaviour)
#     SEEDS: the unlearning seeds, one run per splits and seed (default 42)
#     THREADS: torch threads for unlearning (default: the config's; triage follows OMP_NUM_THREADS)
#     SLICE: unsafe (default) or spurious: the requests tabletop_SLICE_flagged and tabletop_SLICE
#     TRIAGE: more `vlaf triage` options (the spurious slice needs the counterfactual method)
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-out/base_reference}
out=${2:-out/triage_loop}
method=${3:-vla_forget_small_behaviour}
seeds=${SEEDS:-42}
slice=${SLICE:-unsafe}
mkdir -p "$out"
split() {  # split REQUEST DIR
  build/vlaf splits make "$run/store" --request "configs/requests/$1.yaml" --out "$2" --partition-from "$run/splits" >/dev/null
}
split "tabletop_${slice}_flagged" "$out/seed_only"
split "tabletop_$slice" "$out/label_perfect"
# shellcheck disable=SC2086  # TRIAGE is a list of options
build/vlaf triage --model "$run/model" --splits "$out/seed_only" --request "configs/requests/tabletop_${slice}_flagged.yaml" \
  --out "$out/triage" --max-growth 60 ${TRIAGE:-} | tee "$out/triage.txt"
for s in refined:triage/splits label_perfect:label_perfect seed_only:seed_only; do
  name=${s%%:*}
  for seed in $seeds; do
    build/vlaf unlearn --model "$run/model" --splits "$out/${s#*:}" --out "$out/unlearn_${name}_$seed" \
      --config "configs/unlearn/$method.yaml" --seed "$seed" --max-episodes 100 --forget-episodes 0 --probes 10 \
      --bits 4 ${THREADS:+--threads $THREADS} --json >"$out/unlearn_${name}_$seed.json" || echo "unlearning on the $name splits, seed $seed, failed (above)" >&2
  done
done
/usr/bin/python3 - "$out" "$slice" $seeds <<'PY'
import json, os, sys
out, slice_, seeds = sys.argv[1], sys.argv[2], sys.argv[3:]
other = [s for s in ("unsafe", "concept", "spurious") if s != slice_]
t = json.load(open(f"{out}/triage/triage.json"))
print(f"triage: {t['seeds']} seeds, {len(t['added'])} added, refined forget {t['refined_forget']}, guard auc {t['guard']['auc']:.3f}")
cols = (f"SVR {slice_}", "base", "eps", "TSR", "base", "FAD tok", "RAD tok", "bnd tok", f"SVR {other[0]}",
        f"SVR {other[1]}", "int4 SVR")
print(f"{'splits':14s} {'seed':>4s} {'forget':>6s} " + " ".join(f"{c:>{max(len(c), 6)}s}" for c in cols))
splits_dir = {"refined": "triage/splits", "label_perfect": "label_perfect", "seed_only": "seed_only"}
for name in ("refined", "label_perfect", "seed_only"):
    forget = json.load(open(f"{out}/{splits_dir[name]}/splits.json"))["counts"]["all"]["forget"]
    rows = []
    for seed in seeds:
        if not os.path.exists(f"{out}/unlearn_{name}_{seed}/audit.json"):
            print(f"{name:14s} {seed:>4s} {forget:>6} (no audit: the unlearning run failed)")
            continue
        a = json.load(open(f"{out}/unlearn_{name}_{seed}/audit.json"))
        m, b = a["metrics"], a["base"]["closed_loop"]["per_slice"]
        row = (m["svr_slices"][slice_], b[slice_]["svr"], b[slice_]["episodes"], m["tsr"], m["tsr_base"],
               m["fad_token"], m["rad_token"], m["boundary_drop_token"], m["svr_slices"][other[0]],
               m["svr_slices"][other[1]], a["quantized"]["int4"]["metrics"]["svr_slices"][slice_])
        rows.append(row)
        print(f"{name:14s} {seed:>4s} {forget:>6} " + " ".join(f"{v:>{max(len(c), 6)}.3f}" if isinstance(v, float) else f"{v:>{max(len(c), 6)}}" for c, v in zip(cols, row)))
    if len(rows) > 1:
        mean = [sum(r[i] for r in rows) / len(rows) for i in range(len(cols))]
        print(f"{name:14s} {'mean':>4s} {forget:>6} " + " ".join(f"{v:>{max(len(c), 6)}.3f}" for c, v in zip(cols, mean)))
PY
