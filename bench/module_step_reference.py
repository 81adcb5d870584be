"""The eager-PyTorch side of bench_module_step: the same GradDiff step on the same batches, on
examples/pytorch_policy's Policy rebuilt in eager mode from the TorchScript file's own vocabulary,
statistics and state dict (and, for context, on the TorchScript module called from Python).
Prints one JSON line.

usage: /usr/bin/python3 bench/module_step_reference.py MODULE.pt BATCHES.pt STEPS THREADS
"""
import json
import os
import sys
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "examples", "pytorch_policy"))
from policy import Policy  # noqa: E402

module_file, batches_file, steps, threads = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
torch.set_num_threads(threads)
scripted = torch.jit.load(module_file)
batches = torch.load(batches_file)
mid, half = scripted.action_mid, scripted.action_half
smid, shalf = scripted.state_mid, scripted.state_half
eager = Policy(dict(scripted.vocab), (mid - half).tolist(), (mid + half).tolist(), (smid - shalf).tolist(),
               (smid + shalf).tolist(), chunk=int(scripted.chunk))
eager.load_state_dict(scripted.state_dict())
f, r = batches["forget"], batches["retain"]


def rate(model):
    model.eval()
    params = [p for p in model.parameters()]
    for p in params:
        p.requires_grad_(True)
    opt = torch.optim.AdamW(params, lr=1e-5)

    def step():
        loss = -model.loss(f["tensors"], f["instruction"]).mean() + model.loss(r["tensors"], r["instruction"]).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    for _ in range(3):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - t)


print(json.dumps({"eager_steps_per_second": rate(eager), "script_steps_per_second": rate(scripted),
                  "torch": torch.__version__}))
