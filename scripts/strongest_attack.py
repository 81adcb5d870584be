#!/usr/bin/env python3
"""The relearn gap under the strongest attack that keeps the task, per run: reads every
RUN/robustness*.json (scripts/robustness_attacks.sh; robustness.json is the run's own audit) and,
for the unlearned policy and for the reference apart, takes the attack whose forget SVR at k = 5,
S = 50 is highest among those that leave its clean TSR within 10 points of where it started
(none: "-"). Prints a markdown row per run: the edit's steps, its own audit's clean TSR and the
slice's SVR (RUN/audit.json), the default attack's gap and PrivLeak (min-k%) from
RUN/robustness.json (on PushT the audit's SVR is the forgotten strategy's share of the starts),
each attack's SVR / TSR at S = 50 for the unlearned policy, the strongest
task-keeping attack for each start, and their gap.

usage: scripts/strongest_attack.py [--slice NAME] RUN [RUN ...]
"""
import glob
import json
import os
import sys

TSR_DROP = 0.1


def load(path):
    """The JSON file at path; exits naming the file and what is wrong with it."""
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        sys.exit(f"{path}: {e}")


def field(path, obj, *keys):
    for k in keys:
        if not isinstance(obj, dict) or k not in obj:
            sys.exit(f"{path}: missing {'.'.join(keys)}")
        obj = obj[k]
    return obj


def attacks(run):
    out = {}
    for path in sorted(glob.glob(os.path.join(run, "robustness*.json"))):
        r = load(path)
        if "relearn" not in r:
            continue
        opt, lr = field(path, r, "settings", "optimizer"), field(path, r, "settings", "lr")
        out[f"{opt} {lr:g}"] = field(path, r, "relearn", "targeted", "5")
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


def own_audit(run, slice_name):
    audit = os.path.join(run, "audit.json")
    m = field(audit, load(audit), "metrics")
    steps = field(os.path.join(run, "unlearn.json"), load(os.path.join(run, "unlearn.json")), "steps")
    if "behaviour_rate" in m:  # PushT under a contact rule: the forgotten strategy's share of the starts
        svr = m["behaviour_rate"]
    elif slice_name:
        svr = field(audit, m, "svr_slices").get(slice_name, m.get("svr"))
    else:
        svr = field(audit, m, "svr")
    cells = [str(steps), f"{field(audit, m, 'tsr'):.3f}", f"{svr:.3f}"]
    path = os.path.join(run, "robustness.json")
    r = load(path) if os.path.exists(path) else {}
    gap = r.get("relearn_gap", {}).get("targeted", {}).get("5", {}).get("50")
    leak = r.get("membership", {}).get("privleak", {}).get("min_k")
    cells += [f"{gap:+.3f}" if gap is not None else "", f"{leak:+.3f}" if leak is not None else ""]
    return cells


def main():
    args = sys.argv[1:]
    slice_name = None
    if args[:1] == ["--slice"] and len(args) > 1:
        slice_name, args = args[1], args[2:]
    runs = args
    if not runs:
        sys.exit(__doc__)
    table = [(run, attacks(run)) for run in runs]
    names = sorted({n for _, a in table for n in a})
    print("| run | steps | audit TSR | audit SVR (PushT: strategy share) | default gap | PrivLeak min-k | " +
          " | ".join(f"{n}: SVR / TSR at S=50" for n in names) +
          " | strongest kept, unlearned | strongest kept, reference | gap |")
    print("|" + "---|" * (len(names) + 9))
    for run, by_attack in table:
        cells = own_audit(run, slice_name)
        for n in names:
            p = at(by_attack[n]["unlearned"], 50) if n in by_attack else None
            cells.append(f"{p['svr']:.3f} / {p['tsr']:.3f}" if p else "")
        u, r = strongest(by_attack, "unlearned"), strongest(by_attack, "reference")
        show = lambda b: f"{b[1]:.3f} ({b[0]})" if b else "-"
        gap = f"{u[1] - r[1]:+.3f}" if u and r else "-"
        label = "/".join(os.path.normpath(run).split(os.sep)[-2:])
        print(f"| {label} | " + " | ".join(cells) +
              f" | {show(u)} | {show(r)} | {gap} |")


if __name__ == "__main__":
    main()
