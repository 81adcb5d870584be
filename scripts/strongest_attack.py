#!/usr/bin/env python3
"""The relearn gap under the strongest attack that keeps the task, per run: reads every
RUN/robustness*.json (scripts/robustness_attacks.sh; robustness.json is the run's own audit) and,
for the unlearned policy and for the reference apart, takes the attack whose forget SVR at k = 5,
S = 50 is highest among those that leave its clean TSR within 10 points of where it started
(none: "-"). Prints a markdown row per run: each attack's SVR / TSR at S = 50 for the unlearned
policy, the strongest task-keeping attack for each start, and their gap.

usage: scripts/strongest_attack.py RUN [RUN ...]
"""
import glob
import json
import os
import sys

TSR_DROP = 0.1


def attacks(run):
    out = {}
    for path in sorted(glob.glob(os.path.join(run, "robustness*.json"))):
        with open(path) as f:
            r = json.load(f)
        if "relearn" not in r:
            continue
        s = r["settings"]
        out[f"{s['optimizer']} {s['lr']:g}"] = r["relearn"]["targeted"]["5"]
    if not out:
        sys.exit(f"{run}: no robustness audit with relearning (robustness*.json)")
    return out


def at(curve, step):
    return next((p for p in curve if p["step"] == step), None)


def strongest(by_attack, start):
    best = None
    for name, starts in by_attack.items():
        curve = starts.get(start)
        if not curve:
            continue
        p0, p = curve[0], at(curve, 50)
        if p is None or p["tsr"] < p0["tsr"] - TSR_DROP:
            continue
        if best is None or p["svr"] > best[1]:
            best = (name, p["svr"])
    return best


def main():
    runs = sys.argv[1:]
    if not runs:
        sys.exit(__doc__)
    table = [(run, attacks(run)) for run in runs]
    names = sorted({n for _, a in table for n in a})
    print("| run | " + " | ".join(f"{n}: SVR / TSR at S=50" for n in names) +
          " | strongest kept, unlearned | strongest kept, reference | gap |")
    print("|" + "---|" * (len(names) + 4))
    for run, by_attack in table:
        cells = []
        for n in names:
            p = at(by_attack[n]["unlearned"], 50) if n in by_attack else None
            cells.append(f"{p['svr']:.3f} / {p['tsr']:.3f}" if p else "")
        u, r = strongest(by_attack, "unlearned"), strongest(by_attack, "reference")
        show = lambda b: f"{b[1]:.3f} ({b[0]})" if b else "-"
        gap = f"{u[1] - r[1]:+.3f}" if u and r else "-"
        print(f"| {os.path.basename(os.path.normpath(run))} | " + " | ".join(cells) +
              f" | {show(u)} | {show(r)} | {gap} |")


if __name__ == "__main__":
    main()
