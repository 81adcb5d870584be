"""Trains examples/pytorch_policy/policy.py on a store's train split, read with python/vlaforget,
and exports it with torch.jit.script for vlaforget (module.pt + adapter.yaml in OUT).

  python3 train.py --splits SPLITS --out OUT [--store STORE] [--epochs 8] [--exclude-forget]

Nothing here calls vlaforget's C++ code: the data comes from the store and splits files, the
training is plain PyTorch. --exclude-forget trains the retrain-from-scratch reference (the train
split without its forget episodes), the yardstick of unlearning.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "python"))
import vlaforget  # noqa: E402

from policy import IMAGE, Policy  # noqa: E402

TABLE_HALF = 0.25  # the tabletop's half-width in metres (docs/tabletop.md: a 0.5 m table)


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def load_frames(store, episodes, camera, chunk):
    """Images, states, action chunks, instructions and grasp targets of every frame of `episodes`."""
    frames, images, targets = [], [], []
    for e in episodes:
        first, n = store.frame_range(int(e))
        frames.append(np.arange(first, first + n))
        meta = store.metadata(int(e))
        scene = json.loads(meta["scene"]) if isinstance(meta["scene"], str) else meta["scene"]
        g = scene["objects"][meta["grasped"]]
        targets.append(np.repeat([[g["x"] / TABLE_HALF, g["y"] / TABLE_HALF]], n, 0))
    frames = np.concatenate(frames)
    images = np.stack([store.image(int(f), camera) for f in frames])
    ep = store.frames["episode"][frames].astype(np.int64)
    last = np.array([sum(store.frame_range(int(e))) - 1 for e in ep])
    rows = np.minimum(frames[:, None] + np.arange(chunk)[None, :], last[:, None])
    a_dim = len(store.manifest["datasets"][int(store.episodes[ep[0]]["dataset"])]["action_names"])
    s_dim = len(store.manifest["datasets"][int(store.episodes[ep[0]]["dataset"])]["state_names"])
    return {
        "image": torch.from_numpy(images),
        "state": torch.from_numpy(np.array(store.frames["state"][frames, :s_dim], np.float32)),
        "action": torch.from_numpy(np.array(store.frames["action"][rows, :a_dim], np.float32)),
        "instruction": [store.string(int(k)) for k in store.frames["instruction"][frames]],
        "target": torch.from_numpy(np.concatenate(targets).astype(np.float32)),
    }


def vocabulary(instructions):
    words = sorted({w for text in set(instructions)
                    for w in text.lower().replace(",", " ").replace(".", " ").replace("!", " ").split()})
    return {w: i + 2 for i, w in enumerate(words)}  # 0 padding, 1 unknown


def augment(image, gen):
    """+-2 px shifts and +-10% brightness, per example (uint8 NHWC in, uint8 out)."""
    b = image.size(0)
    padded = torch.nn.functional.pad(image.permute(0, 3, 1, 2).float(), (2, 2, 2, 2), mode="replicate")
    dx = torch.randint(0, 5, (b,), generator=gen)
    dy = torch.randint(0, 5, (b,), generator=gen)
    out = torch.stack([padded[i, :, dy[i]:dy[i] + IMAGE, dx[i]:dx[i] + IMAGE] for i in range(b)])
    gain = 1 + (torch.rand(b, 1, 1, 1, generator=gen) - 0.5) * 0.2
    return (out * gain).clamp(0, 255).round().to(torch.uint8).permute(0, 2, 3, 1).contiguous()


def val_loss(model, data, n=4096, batch=256):
    model.eval()
    idx = torch.linspace(0, len(data["instruction"]) - 1, min(n, len(data["instruction"]))).long()
    total = 0.0
    with torch.no_grad():
        for s in range(0, len(idx), batch):
            i = idx[s:s + batch]
            b = {k: data[k][i] for k in ("image", "state", "action")}
            total += model.loss(b, [data["instruction"][j] for j in i.tolist()]).sum().item()
    model.train()
    return total / len(idx)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--splits", required=True)
    p.add_argument("--store", default=None)
    p.add_argument("--out", required=True)
    p.add_argument("--dataset", default="tabletop")
    p.add_argument("--camera", default="image")
    p.add_argument("--chunk", type=int, default=4)
    p.add_argument("--epochs", type=int, default=8)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--locate", type=float, default=1.0, help="weight of the localisation loss")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-episodes", type=int, default=0, help="> 0: train on this many (a smoke run)")
    p.add_argument("--exclude-forget", action="store_true")
    args = p.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)

    splits = vlaforget.Splits(args.splits)
    store = splits.open_store(args.store)
    roles = ["retain", "boundary"] + ([] if args.exclude_forget else ["forget"])
    def episodes(split):
        ids = np.sort(np.concatenate([splits.ids(split, r) for r in roles]))
        ids = [int(e) for e in ids if store.dataset(int(e)) == args.dataset]
        return ids[: args.max_episodes] if args.max_episodes > 0 else ids
    t0 = time.time()
    train = load_frames(store, episodes("train"), args.camera, args.chunk)
    val = load_frames(store, episodes("val")[:400], args.camera, args.chunk)
    n = len(train["instruction"])
    log(f"{n} train frames, {len(val['instruction'])} val frames, decoded in {time.time() - t0:.0f} s")

    d = store.manifest["datasets"][store.datasets.index(args.dataset)]["stats"]
    model = Policy(vocabulary(train["instruction"]), d["action"]["q01"], d["action"]["q99"],
                   d["state"]["q01"], d["state"]["q99"], chunk=args.chunk)
    params = sum(p.numel() for p in model.parameters())
    log(f"{params} parameters")
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=0.01)
    steps = args.epochs * (n // args.batch)
    warm = 100
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / steps))))
    gen = torch.Generator().manual_seed(args.seed)
    history = []
    model.train()
    step = 0
    for epoch in range(args.epochs):
        perm = torch.randperm(n, generator=gen)
        t_epoch, run_l1, run_loc = time.time(), 0.0, 0.0
        for s in range(n // args.batch):
            i = perm[s * args.batch:(s + 1) * args.batch]
            image = augment(train["image"][i], gen)
            instr = [train["instruction"][j] for j in i.tolist()]
            b = {"image": image, "state": train["state"][i], "action": train["action"][i]}
            l1 = model.loss(b, instr).mean()
            loc = ((model.locate(image, b["state"], instr) - train["target"][i]) ** 2).sum(1).mean()
            loss = l1 + args.locate * loc
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            sched.step()
            step += 1
            run_l1 += l1.item()
            run_loc += loc.item()
            if step % 200 == 0:
                log(f"epoch {epoch} step {step}/{steps}: L1 {run_l1 / 200:.4f}, locate {run_loc / 200:.4f}")
                run_l1 = run_loc = 0.0
        v = val_loss(model, val)
        history.append({"epoch": epoch, "val_l1": v, "seconds": time.time() - t_epoch})
        log(f"epoch {epoch} done in {time.time() - t_epoch:.0f} s: val L1 {v:.4f}")
        export(model, args, store, splits, history, f"{args.out}.epochs/epoch_{epoch:02d}")
    export(model, args, store, splits, history, args.out)


ADAPTER = """\
# How vlaforget feeds examples/pytorch_policy's module (docs/byo-policy.md).
dataset: {dataset}
camera: {camera}
image: {{size: {size}, layout: nhwc_uint8, channels: rgb}}
state: all
action: {{chunk: {chunk}, execute: 2, horizon: 60}}
instruction: strings
"""


def export(model, args, store, splits, history, out):
    """The module, scripted in eval mode, with the adapter and train.json, into `out`."""
    model.eval()
    scripted = torch.jit.script(model)
    model.train()
    adapter = ADAPTER.format(dataset=args.dataset, camera=args.camera, size=IMAGE, chunk=args.chunk)
    info = {"store": store.content_hash, "splits": os.path.abspath(args.splits),
            "exclude_forget": args.exclude_forget, "args": vars(args), "history": history}
    vlaforget.save_policy_dir(scripted, adapter, info, out)


if __name__ == "__main__":
    main()
