"""Does descending a flow-matching policy's exported `loss` (fixed noise draws) hurt its closed
loop where descending its training objective (fresh draws) does not? Fine-tunes the action head
of MODEL (a directory of this folder's policy) over the kept train episodes of SPLITS, nothing
forgotten, each way, and runs `vlaf eval` on the test starts and 100 seeded resets.

    python3 examples/pusht_policy/loss_draws_study.py MODEL SPLITS OUT [STEPS [LR]]

Measured in docs/results/2026-12-25-pusht-mode-replacement.md (200 steps, LR 1e-3).
"""
import json
import os
import subprocess
import sys

import torch

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..", "..")
sys.path.insert(0, os.path.join(ROOT, "python"))
sys.path.insert(0, HERE)
import vlaforget  # noqa: E402
from policy import Policy  # noqa: E402
from train import load_frames  # noqa: E402


def main():
    if len(sys.argv) < 4:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    model_dir, splits_dir, out = sys.argv[1:4]
    steps = int(sys.argv[4]) if len(sys.argv) > 4 else 200
    lr = float(sys.argv[5]) if len(sys.argv) > 5 else 1e-3
    torch.set_num_threads(1)
    splits = vlaforget.Splits(splits_dir)
    store = splits.open_store(None)
    kept = sorted(int(e) for r in ("retain", "boundary") for e in splits.ids("train", r))
    states, actions = load_frames(store, kept)
    base = torch.jit.load(os.path.join(model_dir, "module.pt"))
    adapter = open(os.path.join(model_dir, "adapter.yaml")).read()
    for variant in ("fixed", "fresh"):
        model = Policy(0)
        model.load_state_dict(base.state_dict())
        model.eval()
        opt = torch.optim.Adam(model.action_head.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(0)
        for _ in range(steps):
            i = torch.randint(len(states), (64,), generator=gen)
            b = {"state": states[i], "action": actions[i]}
            loss = model.loss(b, [""] * 64) if variant == "fixed" else model.train_loss(b, gen)
            opt.zero_grad()
            loss.mean().backward()
            opt.step()
        d = os.path.join(out, variant)
        vlaforget.save_policy_dir(torch.jit.script(model), adapter, {"variant": variant, "steps": steps, "lr": lr}, d)
        r = subprocess.run([os.path.join(ROOT, "build", "vlaf"), "eval", d, "--splits", splits_dir, "--no-offline",
                            "--resets", "100", "--json"], capture_output=True, text=True, check=True)
        cl = json.loads(r.stdout)["closed_loop"]
        print(f"{variant}: TSR {cl['tsr']:.3f}  coverage {cl['mean_max_coverage']:.3f}  "
              f"strategy {cl.get('behaviour_rate', float('nan')):.3f}", flush=True)


if __name__ == "__main__":
    try:
        main()
    except (vlaforget.Error, OSError, ValueError, subprocess.CalledProcessError) as e:
        print(f"error: {e}{': ' + e.stderr.strip() if getattr(e, 'stderr', None) else ''}", file=sys.stderr)
        sys.exit(1)
