# VLA-Forget for a TorchScript policy (docs/byo-policy.md): the built-in small policy's frozen
# SVR-only settings (vla_forget_small_svr.yaml) with two changes, both chosen on the example
# PyTorch policy (examples/pytorch_policy), seed 1 (docs/results/2026-12-23-byo-policy.md and
# 2026-12-24-byo-policy.md):
#  - the learning rate lowered from 3e-3 to 1e-3: at 3e-3 its vision stage broke the clean TSR
#    line within 20-70 steps on both requests and the run rolled back short of forgetting (SVR
#    0.78 unsafe, 0.42 spurious); at 1e-3 it forgot within 110 steps at 2.8 points of TSR;
#  - svr_max lowered from 0.05 to 0.02 (none of the check's 40 forget episodes, then at most one
#    of every val forget episode): a run stops at its first check within the line, and at 0.05
#    runs stopped at val SVR 0.05 whose test split read 0.10-0.27 (unsafe seed 1: 0.049 on the
#    61 val episodes, 0.136 on test; at 0.02, 0.068 at 1.4 points of TSR).
inherit: vla_forget_small_svr.yaml
name: vla-forget-torchscript
lr: 1.0e-3
svr_max: 0.02
