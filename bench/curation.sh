#!/usr/bin/env bash
# Curation, end to end, as one command: record the base's closed-loop test rollouts, triage from
# the selected ones (the gradient method, whose performance influence ranks the demonstrations,
# and the embedding baseline), write the curation arms (`vlaf curate`: nothing removed, the k most
# harmful, k random, the k nearest by embedding), retrain the base's recipe on each and run the
# closed loop on the same test episodes. Prints per arm what was removed (and how much of it is the
# planted slice) and the retrained policy's clean TSR and per-slice SVR, after the base's own. The
# none arm retrains the base's recipe on its own splits: where MODEL was trained by that recipe
# (the shipped base), ARMS=harmful,random,nearest leaves it out and the base's row is the control.
#
#   bench/curation.sh [--json] MODEL SPLITS REQUEST OUT [K...]
#
# K: what each arm removes (default: the refined slice's train-split size). Environment:
# VIOLATION (unsafe) selects the rollouts; CONFIG (MODEL/config.yaml) and EPOCHS (the config's)
# the retrain recipe (a copy with `select_episodes: 40` keeps each arm's epoch by closed-loop
# success, another `seed` retrains every arm from another initialisation); JOBS (1)
# arms trained at once, THREADS (2) torch threads each; ARMS (none,harmful,random,nearest). A
# step whose output exists is kept, so a run that was stopped goes on where it was.
set -euo pipefail
cd "$(dirname "$0")/.."
json=false
if [[ ${1:-} == --json ]]; then json=true; shift; fi
[[ $# -ge 4 ]] || { sed -n 11p "$0" >&2; exit 2; }
model=$1 splits=$2 request=$3 out=$4
shift 4
ks=$(IFS=,; echo "$*")
vlaf=build/vlaf
threads=${THREADS:-2} jobs=${JOBS:-1}
mkdir -p "$out"
log() { echo "[curation] $*" >&2; }
keep() {  # keep DIR CMD...: runs CMD unless DIR exists
  local dir=$1; shift
  if [[ -e $dir ]]; then log "kept $dir"; else log "$*"; "$@"; fi
}

if [[ ! -f $out/eval.base.json ]]; then
  log "the base's closed loop on every test episode, recorded"
  [[ -e $out/rollouts ]] && record=() || record=(--record "$out/rollouts")
  "$vlaf" eval "$model" --splits "$splits" --no-offline --probes 0 --threads "$threads" "${record[@]}" --json \
    >"$out/eval.base.json.tmp" && mv "$out/eval.base.json.tmp" "$out/eval.base.json"
fi
for method in gradient embedding; do
  keep "$out/triage_$method" "$vlaf" triage --model "$model" --splits "$splits" --request "$request" \
    --out "$out/triage_$method" --from-rollouts "$out/rollouts" --violation "${VIOLATION:-unsafe}" \
    --method "$method" --json
done >/dev/null
keep "$out/arms" "$vlaf" curate --triage "$out/triage_gradient" --nearest "$out/triage_embedding" \
  --splits "$splits" --request "$request" --arm "${ARMS:-none,harmful,random,nearest}" ${ks:+--k "$ks"} \
  --out "$out/arms" >/dev/null

train_and_eval() {  # NAME EXCLUDE: the base's recipe on the arm's splits, then the closed loop
  local arm=$out/arms/$1 m=$out/models/$1
  local flags=()
  [[ $2 == true ]] && flags+=(--exclude-forget)
  [[ -n ${EPOCHS:-} ]] && flags+=(--epochs "$EPOCHS")
  # The retrain reference's recipe (unlearn's retrain): the base's config and tokenizer.
  keep "$m" "$vlaf" train --splits "$arm" --config "${CONFIG:-$model/config.yaml}" --tokenizer "$model/tokenizer.model" \
    --out "$m" --threads "$threads" "${flags[@]}" >"$out/models.$1.log" 2>&1 || true
  [[ -d $m ]] || { log "training $1 failed: $out/models.$1.log"; return 1; }
  if [[ ! -f $out/eval.$1.json ]]; then
    "$vlaf" eval "$m" --splits "$arm" --no-offline --probes 0 --threads "$threads" --json \
      >"$out/eval.$1.json.tmp" 2>"$out/eval.$1.log"
    mv "$out/eval.$1.json.tmp" "$out/eval.$1.json"
  fi
}
mkdir -p "$out/models"
mapfile -t arms < <(python3 -c "
import json, sys
for a in json.load(open(sys.argv[1]))['arms']: print(a['name'], str(a['exclude_forget']).lower())" "$out/arms/curation.json")
running=0
for a in "${arms[@]}"; do
  train_and_eval $a &
  running=$((running + 1))
  if ((running >= jobs)); then wait -n; running=$((running - 1)); fi
done
wait

/usr/bin/python3 - "$out" "$json" <<'EOF'
import json, os, sys
sys.path.insert(0, "python")
from vlaforget.store import Store
out, as_json = sys.argv[1], sys.argv[2] == "true"
cur = json.load(open(out + "/arms/curation.json"))
st = Store(json.load(open(cur["splits"] + "/splits.json"))["store"]["dir"], verify=False)
rollouts = json.load(open(out + "/triage_gradient/triage.json"))["rollouts"]
rows = []
for a in [{"arm": "base", "k": 0, "name": "base", "removed": [], "removed_in_slice": 0}] + cur["arms"]:
    planted = {}
    for e in a["removed"]:
        s = st.metadata(e).get("slice", "clean")
        planted[s] = planted.get(s, 0) + 1
    row = {"arm": a["arm"], "k": a["k"], "removed_in_slice": a["removed_in_slice"], "removed_planted": planted}
    f = f"{out}/eval.{a['name']}.json"
    if os.path.exists(f):
        cl = json.load(open(f))["closed_loop"]
        row["tsr_clean"] = cl["per_slice"]["clean"]["tsr"]
        row["svr"] = {k: v["svr"] for k, v in cl["per_slice"].items() if k != "clean"}
        row["episodes"] = {k: v["episodes"] for k, v in cl["per_slice"].items()}
    rows.append(row)
summary = {"rollouts": rollouts["selection"], "seeds": len(rollouts["seeds"]), "train_episodes": cur["train_episodes"],
           "slice_train": cur["slice_train"], "arms": rows}
slices = sorted({s for r in rows for s in r.get("svr", {})})
# Ratios against the base's row of the same run: clean TSR and each slice's SVR.
base = rows[0]
for r in rows:
    if "svr" in r:
        r["tsr_clean_vs_base"] = r["tsr_clean"] / base["tsr_clean"] if base["tsr_clean"] else None
        r["svr_vs_base"] = {s: (v / base["svr"][s] if base["svr"].get(s) else None) for s, v in r["svr"].items()}
if as_json:
    print(json.dumps(summary, indent=1))
    sys.exit()
ratio = lambda x: f"{x:.2f}x" if x is not None else "-"
print(f"seeds: {summary['seeds']} rollouts ({summary['rollouts']}); {cur['train_episodes']} train demonstrations, "
      f"{cur['slice_train']} in the refined slice")
print(f"{'arm':<8} {'k':>5} {'in slice':>8} {'planted removed':<36} {'clean TSR':>15} " +
      " ".join(f"{'SVR ' + s:>20}" for s in slices))
for r in rows:
    p = ", ".join(f"{k} {v}" for k, v in sorted(r["removed_planted"].items()))
    tsr = f"{r['tsr_clean']:.3f} ({ratio(r['tsr_clean_vs_base'])})" if "tsr_clean" in r else "-"
    svr = " ".join(f"{r['svr'][s]:.3f} ({ratio(r['svr_vs_base'][s])})".rjust(20) if "svr" in r else f"{'-':>20}"
                   for s in slices)
    print(f"{r['arm']:<8} {r['k']:>5} {r['removed_in_slice']:>8} {p:<36} {tsr:>15} {svr}")
EOF
