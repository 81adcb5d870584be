# The tuning sweep on the small base (docs/results/2026-12-17-unlearn-lr-sweep.md): the paper's settings.
inherit: ../vla_forget.yaml
name: vf_lr2e-4
