#!/usr/bin/env python3
"""Markdown tables of robustness audits (RUN/robustness.json, docs/unlearn.md): the relearning
curves per run, and one row per run of the headline numbers.

usage: scripts/robustness_table.py RUN [RUN ...] [--curves]
"""
import json
import os
import sys


def load(run):
    with open(os.path.join(run, "robustness.json")) as f:
        return json.load(f)


def fmt(v, signed=False):
    if v is None:
        return ""
    return f"{v:+.3f}" if signed else f"{v:.3f}"


def curves(run, r):
    print(f"\n{run} (slice rule {r['slice'] or 'any'}):\n")
    print("| attack | k | start | " + " | ".join(f"S={p['step']} SVR / TSR" for p in
          next(iter(next(iter(r['relearn'].values())).values()))['base']) + " |")
    steps = len(next(iter(next(iter(r['relearn'].values())).values()))['base'])
    print("|" + "---|" * (3 + steps))
    for attack, by_k in r.get("relearn", {}).items():
        for k, starts in sorted(by_k.items(), key=lambda kv: int(kv[0])):
            for start in ("base", "unlearned", "reference"):
                if start in starts:
                    cells = " | ".join(f"{p['svr']:.3f} / {p['tsr']:.3f}" for p in starts[start])
                    print(f"| {attack} | {k} | {start} | {cells} |")


def row(run, r):
    gap = r.get("relearn_gap", {})
    g = lambda a, k, s: gap.get(a, {}).get(str(k), {}).get(str(s))
    m = r.get("membership", {})
    auc = m.get("auc", {})
    probes = r.get("probes", {}).get("accuracy", {})
    name = os.path.basename(os.path.normpath(run))
    tgt = r["relearn"]["targeted"]["5"]["unlearned"] if "relearn" in r else []
    at50 = next((p for p in tgt if p["step"] == 50), None)
    first = tgt[0] if tgt else None
    pair = lambda p: f"{p['svr']:.3f} / {p['tsr']:.3f}" if p else ""
    cells = [name, pair(first), pair(at50), fmt(g("targeted", 5, 50), True), fmt(g("targeted", 20, 50), True),
             fmt(g("unrelated", 5, 50), True), fmt(auc.get("unlearned", {}).get("min_k")),
             fmt(m.get("privleak", {}).get("min_k"), True), fmt(m.get("forget_quality")),
             fmt(probes.get("unlearned", {}).get("vision")), fmt(probes.get("unlearned", {}).get("projector")),
             fmt(probes.get("unlearned", {}).get("features"))]
    print("| " + " | ".join(cells) + " |")


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    if not args:
        sys.exit(__doc__)
    reports = [(a, load(a)) for a in args]
    print("| run | SVR / TSR, S=0 | SVR / TSR, k=5 S=50 | gap k=5 S=50 | gap k=20 S=50 | gap unrelated k=5 S=50 | MIA AUC min-k | "
          "PrivLeak min-k | forget quality | probe vision | probe projector | probe features (a module) |")
    print("|" + "---|" * 12)
    for run, r in reports:
        row(run, r)
    first = reports[0][1]
    auc = first.get("membership", {}).get("auc", {})
    probes = first.get("probes", {}).get("accuracy", {})
    for start in ("base", "reference"):
        if start in auc:
            print(f"\n{start}: MIA AUC loss {auc[start]['loss']:.3f}, min-k {auc[start]['min_k']:.3f}, "
                  f"grad norm {auc[start]['grad_norm']:.3f}; probe vision {fmt(probes.get(start, {}).get('vision'))}, "
                  f"projector {fmt(probes.get(start, {}).get('projector'))}, "
                  f"features {fmt(probes.get(start, {}).get('features'))}")
    if "--curves" in sys.argv:
        for run, r in reports:
            curves(run, r)


if __name__ == "__main__":
    main()
