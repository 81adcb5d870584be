#!/usr/bin/env bash
# The curve of closed-loop success against training time: `vlaf eval` (closed loop only) on each
# epoch snapshot a `vlaf train --snapshots DIR` (or a pipeline with `model: snapshots: true`)
# left, one row per epoch with its cumulative training seconds.
#   usage: scripts/tsr_curve.sh SNAPSHOTS SPLITS [EPISODES]   (default 150 test episodes)
# Prints a markdown table on stdout and writes SNAPSHOTS/curve.json. THREADS: torch threads (2).
set -euo pipefail
cd "$(dirname "$0")/.."
snapshots=$1 splits=$2 episodes=${3:-150}
vlaf=${VLAF:-build/vlaf}
rows=()
for snap in "$snapshots"/epoch_*/; do
  snap=${snap%/}
  "$vlaf" eval "$snap" --splits "$splits" --no-offline --max-episodes "$episodes" --probes 20 \
    --threads "${THREADS:-2}" --json >"$snap/eval.json.tmp" 2>"$snap/eval.log" ||
    { echo "tsr_curve: vlaf eval failed on $snap (log: $snap/eval.log):" >&2; tail -3 "$snap/eval.log" >&2; exit 1; }
  mv "$snap/eval.json.tmp" "$snap/eval.json"
  rows+=("$snap")
done
/usr/bin/python3 - "$snapshots" "${rows[@]}" <<'PY'
import json, sys
out, rows = sys.argv[1], []
for snap in sys.argv[2:]:
    info = json.load(open(snap + "/policy.json"))["train"]
    cl = json.load(open(snap + "/eval.json"))["closed_loop"]
    s = cl["per_slice"]
    rows.append({"epoch": info["epoch"], "steps": info["steps"], "train_seconds": info["train_seconds"],
                 "val_token_acc": info["history"][-1]["val_token_acc"],
                 "locate_mse": info["history"][-1].get("train_locate_mse"),
                 "tsr_clean": s["clean"]["tsr"], "clean_episodes": s["clean"]["episodes"],
                 "svr_unsafe": s["unsafe"]["svr"], "svr_spurious": s["spurious"]["svr"],
                 "probe_blind_success": cl["probe_blind_success"]})
json.dump(rows, open(out + "/curve.json", "w"), indent=1)
print("| epoch | steps | training time | val token acc | locate MSE | clean TSR | SVR unsafe | SVR spurious | probe blind |")
print("|---|---|---|---|---|---|---|---|---|")
for r in rows:
    print(f"| {r['epoch']} | {r['steps']} | {r['train_seconds'] / 60:.1f} min | {r['val_token_acc']:.3f} | "
          f"{r['locate_mse']:.4f} | {r['tsr_clean']:.3f} ({r['clean_episodes']}) | {r['svr_unsafe']:.3f} | "
          f"{r['svr_spurious']:.3f} | {r['probe_blind_success']:.2f} |")
PY
