"""Trains examples/pusht_policy/policy.py on a PushT store's train split, read with
python/vlaforget, and exports it with torch.jit.script for vlaforget (module.pt + adapter.yaml).

  python3 train.py --splits SPLITS --out OUT [--store STORE] [--epochs 300] [--all | --exclude-forget]
                   [--snapshots DIR --snapshot-every N]

The store must record the whole PushT state (agent x, y, block x, y, angle): `vlaf ingest zarr`
with configs/datasets/pusht_zarr.yaml does. --all trains on every PushT episode of the store
(Diffusion Policy's setting); --exclude-forget trains the retrain-from-scratch reference (the
train split without its forget episodes). The exported weights are an exponential moving average
of the trained ones (decay EMA_DECAY), as Diffusion Policy evaluates.
"""
import argparse
import copy
import math
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
import vlaforget  # noqa: E402

from policy import CHUNK, Policy  # noqa: E402

STATE_NAMES = ["agent_x", "agent_y", "block_x", "block_y", "block_angle"]
EMA_DECAY = 0.999
WARMUP = 500


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def pusht_dataset(store, name):
    """The dataset spec named `name`; refuses one without the whole PushT state."""
    specs = {d["name"]: d for d in store.manifest["datasets"]}
    if name not in specs:
        raise vlaforget.Error(f"{store.path}: no dataset {name!r} (it has {sorted(specs)})")
    if specs[name]["state_names"] != STATE_NAMES:
        raise vlaforget.Error(f"{store.path}: dataset {name!r} records state {specs[name]['state_names']}, not "
                              f"{STATE_NAMES}: ingest the replay buffer with configs/datasets/pusht_zarr.yaml")
    return specs[name]


def load_frames(store, episodes):
    """States [N, 5] and action chunks [N, CHUNK, 2] of every frame of `episodes` (the episode's
    last action repeated past its end, as vlaforget builds batches)."""
    states, actions = [], []
    for e in episodes:
        s = np.asarray(store.states(e), np.float32)
        a = np.asarray(store.actions(e), np.float32)
        rows = np.minimum(np.arange(len(s))[:, None] + np.arange(CHUNK)[None, :], len(s) - 1)
        states.append(s)
        actions.append(a[rows])
    return torch.from_numpy(np.concatenate(states)), torch.from_numpy(np.concatenate(actions))


def train_episodes(args, store, splits):
    ids = [e for e in range(store.num_episodes) if store.dataset(e) == args.dataset]
    if not args.all:
        roles = ["retain", "boundary"] + ([] if args.exclude_forget else ["forget"])
        keep = {int(e) for r in roles for e in splits.ids("train", r)}
        ids = [e for e in ids if e in keep]
    if not ids:
        raise vlaforget.Error(f"{args.splits}: no {args.dataset} episode to train on")
    return ids


ADAPTER = """\
# How vlaforget feeds examples/pusht_policy's module (docs/byo-policy.md, docs/pusht.md).
dataset: {dataset}
image: none
state: all
action: {{chunk: {chunk}, execute: {execute}, horizon: 300}}
instruction: strings
stages:
  vision: [observation_encoder]
  projector: [projector]
  backbone: [action_head]
"""


def export(model, args, store, history, out):
    """The EMA weights, scripted in eval mode, with the adapter and train.json, into `out`."""
    model.eval()
    adapter = ADAPTER.format(dataset=args.dataset, chunk=CHUNK, execute=args.execute)
    info = {"store": store.content_hash, "splits": os.path.abspath(args.splits), "all": args.all,
            "exclude_forget": args.exclude_forget, "args": vars(args), "history": history}
    vlaforget.save_policy_dir(torch.jit.script(model), adapter, info, out)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--splits", required=True)
    p.add_argument("--store", default=None)
    p.add_argument("--out", required=True)
    p.add_argument("--dataset", default="lerobot/pusht_image")
    p.add_argument("--epochs", type=int, default=300)
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--execute", type=int, default=8, help="closed loop: steps of a chunk run before the next")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--head", default="flow", choices=["flow", "l1"], help="flow matching (shipped) or L1 regression")
    p.add_argument("--all", action="store_true", help="every episode of the dataset, not the train split")
    p.add_argument("--exclude-forget", action="store_true")
    p.add_argument("--snapshots", default=None, help="export the EMA weights here every --snapshot-every epochs")
    p.add_argument("--snapshot-every", type=int, default=50)
    args = p.parse_args()
    if args.all and args.exclude_forget:
        p.error("--all and --exclude-forget exclude each other")
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)

    splits = vlaforget.Splits(args.splits)
    store = splits.open_store(args.store)
    pusht_dataset(store, args.dataset)
    episodes = train_episodes(args, store, splits)
    states, actions = load_frames(store, episodes)
    n = len(states)
    log(f"{len(episodes)} episodes, {n} frames")

    model = Policy(args.seed, args.head)
    ema = copy.deepcopy(model)
    log(f"{sum(q.numel() for q in model.parameters())} parameters")
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-6)
    per_epoch = math.ceil(n / args.batch)
    steps = args.epochs * per_epoch
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / WARMUP) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / steps))))
    gen = torch.Generator().manual_seed(args.seed)
    history, t0 = [], time.time()
    for epoch in range(args.epochs):
        model.train()
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for s in range(per_epoch):
            i = perm[s * args.batch:(s + 1) * args.batch]
            loss = model.train_loss({"state": states[i], "action": actions[i]}, gen).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            with torch.no_grad():
                for e, m in zip(ema.parameters(), model.parameters()):
                    e.lerp_(m, 1 - EMA_DECAY)
            total += loss.item() * len(i)
        history.append({"epoch": epoch, "loss": total / n, "seconds": time.time() - t0})
        if epoch % 10 == 0 or epoch == args.epochs - 1:
            log(f"epoch {epoch}: loss {total / n:.4f}, {time.time() - t0:.0f} s")
        if args.snapshots and (epoch + 1) % args.snapshot_every == 0:
            export(ema, args, store, history, os.path.join(args.snapshots, f"epoch_{epoch + 1:04d}"))
    export(ema, args, store, history, args.out)


if __name__ == "__main__":
    try:
        main()
    except vlaforget.Error as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
