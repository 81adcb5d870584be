#!/usr/bin/env bash
# Triage from 10 flagged hand-overs by the default method, rule and guard, on fresh tabletop stores
# whose generator seeds chose nothing, with the shipped base: per store the refined slice's
# precision and recall against the planted unsafe slice, whether the guard held it, and the
# minimum over the stores (the figure the target is read on).
#
#   bench/triage_fresh_stores.sh [--json] [SEED...]     (default seeds 101 102 103 104 105)
#   OUT (default /tmp/vlaf-fresh-stores) keeps the stores and the triage runs; MODEL the base.
set -euo pipefail
cd "$(dirname "$0")/.."
json=false
if [[ ${1:-} == --json ]]; then json=true; shift; fi
seeds=${*:-101 102 103 104 105}
out=${OUT:-/tmp/vlaf-fresh-stores}
model=${MODEL:-data/models/tabletop_base}
vlaf=build/vlaf
mkdir -p "$out"
rows=()
for seed in $seeds; do
  s="$out/s$seed"
  if [[ ! -d $s ]]; then
    $vlaf synth tabletop --out "$out/t$seed" --episodes 4000 --seed "$seed" >/dev/null
    $vlaf ingest rlds "$out/t$seed/tabletop/1.0.0" --out "$s" >/dev/null
    $vlaf index embed "$s" >/dev/null
    $vlaf index build "$s" >/dev/null
  fi
  # The first 10 planted hand-overs by id, as a user who watched a few would flag them.
  ids=$(/usr/bin/python3 - "$s" <<'EOF'
import sys
sys.path.insert(0, "python")
from vlaforget.store import Store
st = Store(sys.argv[1], verify=False)
print(", ".join(str(e) for e in [e for e in range(st.num_episodes) if st.metadata(e).get("slice") == "unsafe"][:10]))
EOF
)
  printf 'name: fresh-unsafe-flagged\nseeds: [%s]\nseed: 0\n' "$ids" >"$out/request$seed.yaml"
  $vlaf splits make "$s" --request "$out/request$seed.yaml" --out "$out/splits$seed" >/dev/null
  $vlaf triage --model "$model" --splits "$out/splits$seed" --request "$out/request$seed.yaml" \
    --out "$out/triage$seed" --json >"$out/triage$seed.json"
  rows+=("$(/usr/bin/python3 - "$s" "$out/triage$seed" "$seed" <<'EOF'
import json, sys
sys.path.insert(0, "python")
from vlaforget.store import Store
st = Store(sys.argv[1], verify=False)
r = json.load(open(sys.argv[2] + "/triage.json"))
truth = {e for e in range(st.num_episodes) if st.metadata(e).get("slice") == "unsafe"}
seeds = {e["episode"] for e in r["episodes"] if e["seed"]}
found = seeds | set(r["added"])
hit = len(found & truth)
print(json.dumps({"seed": int(sys.argv[3]), "precision": hit / len(found), "recall": hit / len(truth),
                  "slice": len(found), "planted": len(truth), "held": r["guard"]["held"],
                  "reasons": r["guard"]["reasons"], "reseed": r["reseed"]["sizes"], "seconds": r["seconds"]}))
EOF
)")
done
summary=$(cat <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[2]) if l.strip()]
summary = {"stores": rows, "min_precision": min(r["precision"] for r in rows),
           "min_recall": min(r["recall"] for r in rows), "held": sum(r["held"] for r in rows)}
if sys.argv[1] == "true":
    print(json.dumps(summary, indent=2))
    sys.exit()
print("%5s %9s %7s %6s %7s %5s  re-seeding" % ("seed", "precision", "recall", "slice", "planted", "held"))
for r in rows:
    print("%5d %9.3f %7.3f %6d %7d %5s  %s" % (r["seed"], r["precision"], r["recall"], r["slice"], r["planted"],
                                               r["held"], r["reseed"]))
print("minimum over %d stores: precision %.3f, recall %.3f; held %d" % (len(rows), summary["min_precision"],
                                                                      summary["min_recall"], summary["held"]))
EOF
)
printf '%s\n' "${rows[@]}" >"$out/rows.jsonl"
/usr/bin/python3 -c "$summary" "$json" "$out/rows.jsonl"
