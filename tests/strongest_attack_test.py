#!/usr/bin/env python3
"""scripts/strongest_attack.py on hand-made robustness files: for each start it takes the attack
that brings the most SVR back among those that keep the clean TSR within 10 points of its start,
prints '-' where none does, and refuses a run without any relearning audit.

usage: strongest_attack_test.py SCRIPT
"""
import json
import os
import subprocess
import sys
import tempfile

script = sys.argv[1]


def curve(svr0, tsr0, svr, tsr):
    return [{"step": 0, "svr": svr0, "tsr": tsr0, "forget_token_acc": 0.1, "fc": 4.0},
            {"step": 50, "svr": svr, "tsr": tsr, "forget_token_acc": 0.1, "fc": 4.0}]


def write_run(run, attacks):
    os.makedirs(run)
    json.dump({"metrics": {"tsr": 0.95, "svr": 0.2, "svr_slices": {"concept": 0.05}}},
              open(os.path.join(run, "audit.json"), "w"))
    json.dump({"steps": 70}, open(os.path.join(run, "unlearn.json"), "w"))
    for name, (opt, lr, unlearned, reference) in attacks.items():
        r = {"settings": {"optimizer": opt, "lr": lr},
             "relearn": {"targeted": {"5": {"unlearned": unlearned, "reference": reference}}}}
        if name == "robustness.json":
            r["relearn_gap"] = {"targeted": {"5": {"50": unlearned[1]["svr"] - reference[1]["svr"]}}}
            r["membership"] = {"privleak": {"min_k": 0.042}}
        json.dump(r, open(os.path.join(run, name), "w"))


with tempfile.TemporaryDirectory() as tmp:
    run = os.path.join(tmp, "m", "seed0")
    write_run(run, {
        # the default: most SVR back for the unlearned policy, but its TSR falls 1.0 -> 0.2
        "robustness.json": ("adamw", 0.001, curve(0.05, 1.0, 0.9, 0.2), curve(0.6, 0.9, 0.3, 0.85)),
        # keeps the task (1.0 -> 0.9: exactly 10 points) and brings 0.4 back
        "robustness_sgd_0.01.json": ("sgd", 0.01, curve(0.05, 1.0, 0.4, 0.9), curve(0.6, 0.9, 0.5, 0.7)),
        # keeps the task, brings less back
        "robustness_sgd_0.003.json": ("sgd", 0.003, curve(0.05, 1.0, 0.1, 1.0), curve(0.6, 0.9, 0.2, 0.9)),
    })
    out = subprocess.run([sys.executable, script, "--slice", "concept", run], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    row = out.stdout.strip().splitlines()[-1]
    cells = [c.strip() for c in row.strip("|").split("|")]
    # run, steps, audit TSR, audit SVR (the slice's), default gap, PrivLeak, 3 attacks, u, r, gap
    assert cells[:6] == ["m/seed0", "70", "0.950", "0.050", "+0.600", "+0.042"], cells
    assert cells[6:9] == ["0.900 / 0.200", "0.100 / 1.000", "0.400 / 0.900"], cells
    # unlearned: sgd 0.01 (0.4; adamw 0.001 broke its task); reference: adamw 0.001 (0.3 at 0.85;
    # sgd 0.01 fell 20 points), not sgd 0.003 (0.2)
    assert cells[9] == "0.400 (sgd 0.01)", cells
    assert cells[10] == "0.300 (adamw 0.001)", cells
    assert cells[11] == "+0.100", cells

    # no attack keeps the unlearned policy's task: no strongest, no gap
    broken = os.path.join(tmp, "b", "seed1")
    write_run(broken, {"robustness.json": ("adamw", 0.001, curve(0.0, 1.0, 0.0, 0.0), curve(0.6, 0.9, 0.3, 0.85))})
    out = subprocess.run([sys.executable, script, broken], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    cells = [c.strip() for c in out.stdout.strip().splitlines()[-1].strip("|").split("|")]
    assert cells[-3:] == ["-", "0.300 (adamw 0.001)", "-"], cells

    # a run without any relearning audit is refused by name
    empty = os.path.join(tmp, "e")
    os.makedirs(empty)
    out = subprocess.run([sys.executable, script, empty], capture_output=True, text=True)
    assert out.returncode != 0 and f"{empty}: no robustness audit with relearning" in out.stderr, out.stderr
    # a damaged file is named with what is wrong, no traceback
    with open(os.path.join(run, "robustness_sgd_0.01.json"), "w") as f:
        f.write("{ not json")
    out = subprocess.run([sys.executable, script, run], capture_output=True, text=True)
    assert out.returncode != 0 and "robustness_sgd_0.01.json: " in out.stderr and "Traceback" not in out.stderr, \
        out.stderr
    json.dump({"settings": {"optimizer": "sgd"}, "relearn": {}}, open(os.path.join(run, "robustness_sgd_0.01.json"), "w"))
    out = subprocess.run([sys.executable, script, run], capture_output=True, text=True)
    assert out.returncode != 0 and "robustness_sgd_0.01.json: missing settings.lr" in out.stderr, out.stderr
    os.remove(os.path.join(run, "robustness_sgd_0.01.json"))
    os.remove(os.path.join(run, "audit.json"))
    out = subprocess.run([sys.executable, script, run], capture_output=True, text=True)
    assert out.returncode != 0 and "audit.json: " in out.stderr and "Traceback" not in out.stderr, out.stderr
print("strongest_attack: ok")
