# VLA-Forget for a TorchScript policy (docs/byo-policy.md): the built-in small policy's frozen
# SVR-only settings (vla_forget_small_svr.yaml) with the learning rate lowered from 3e-3 to
# 1e-3. Chosen on the example PyTorch policy (examples/pytorch_policy), seed 1 of the unsafe
# request: at 3e-3 its vision stage broke the clean TSR line within 20-70 steps on both requests
# and the run rolled back short of forgetting (SVR 0.78 unsafe, 0.42 spurious); at 1e-3 it
# forgot within 110 steps at 2.8 points of TSR.
inherit: vla_forget_small_svr.yaml
name: vla-forget-torchscript
lr: 1.0e-3
