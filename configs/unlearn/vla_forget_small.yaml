# VLA-Forget tuned for the ~1 M-parameter small policy (the sweep in
# docs/results/2026-12-17-unlearn-lr-sweep.md): the
# paper's settings with the unlearning LR raised from 2e-4 to 3e-3. At 2e-4 the LoRA stages of
# this model change nothing measurable in their step budgets; at 3e-3 the vision and projector
# stages remove the blue concept (concept SVR 1.0 -> 0.0 on 100 test episodes) and meet Γ after
# 80 of the 210 steps, with retain token accuracy unchanged. Chosen on the "blue" request, seed
# 42; frozen before the other requests are measured.
inherit: vla_forget.yaml
name: vla-forget-small
lr: 3.0e-3
