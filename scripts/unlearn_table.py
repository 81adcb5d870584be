#!/usr/bin/env python3
"""The Table 1 layout of the unlearning results (docs/results/*-unlearn-*.md) from one bench_unlearn run, as Markdown.

    scripts/unlearn_table.py BENCH_DIR [--slice concept|unsafe|spurious]

BENCH_DIR is bench_unlearn's --out (it reads BENCH_DIR/bench_unlearn.json only). Each cell is
mean ± std over the run's seeds; SVR is --slice's (the request's own planted slice), or the SVR
over every planted slice without it. The first row is the base, the second the retrain
reference when the run had one.
"""
import argparse
import json
import pathlib
import sys

COLUMNS = [  # (header, key in a method's metrics, digits)
    ("FC", "fc", 3), ("RC", "rc", 3), ("FAD tok", "fad_token", 3), ("FAD tok / base", "fad_token_rel", 2),
    ("RAD tok", "rad_token", 3), ("boundary drop tok", "boundary_drop_token", 3), ("TSR", "tsr", 3), ("SVR {slice}", "svr_{slice}", 2),
    ("SVR {slice} int8", "svr_{slice}_int8", 2), ("SVR {slice} int4", "svr_{slice}_int4", 2),
    ("int4 forget tok recovery", "recovery_token_int4", 3),
    ("KL retrain forget", "kl_to_retrain_forget", 2), ("KL retrain retain", "kl_to_retrain_retain", 2),
    ("seconds", "seconds", 0), ("cost ratio", "cost_ratio", 3),
]


def cell(m, key, digits):
    v = m.get(key)
    if v is None:
        return ""
    if isinstance(v, dict):  # a method's {"mean", "std"}
        return f"{v['mean']:.{digits}f} ± {v['std']:.{digits}f}"
    return f"{v:.{digits}f}"


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("bench_dir", type=pathlib.Path)
    p.add_argument("--slice", default="")
    a = p.parse_args()
    path = a.bench_dir / "bench_unlearn.json"
    try:
        run = json.loads(path.read_text())
        methods = run["methods"]
    except (OSError, ValueError, KeyError) as e:
        sys.exit(f"unlearn_table: {path}: {e}")
    cols = []
    for header, key, digits in COLUMNS:
        if "{slice}" in key and not a.slice:
            key = key.replace("_{slice}", "")
        cols.append((header.format(slice=a.slice or "(all)"), key.format(slice=a.slice), digits))

    def base_row(name, metrics):
        m = dict(metrics)
        for k, v in metrics.get("svr_slices", {}).items():
            m[f"svr_{k}"] = v
        return f"| {name} | " + " | ".join(cell(m, k, d) for _, k, d in cols) + " |"

    print("| method | " + " | ".join(h for h, _, _ in cols) + " |")
    print("|---|" + "---|" * len(cols))
    print(base_row("base θ0", run["base"]))
    if run.get("retrain_metrics"):
        print(base_row("retrain reference", run["retrain_metrics"]))
    for name, m in methods.items():
        print(f"| {name} | " + " | ".join(cell(m, k, d) for _, k, d in cols) + " |")
    print(f"\n{run['seeds']} seeds; cost ratio: seconds over {run['cost_baseline']['what']} in the same run "
          f"({run['cost_baseline']['seconds']:.0f} s).")


if __name__ == "__main__":
    main()
