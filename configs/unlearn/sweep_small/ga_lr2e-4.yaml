# The tuning sweep: GA at the paper's LR (the same budget as VLA-Forget).
inherit: ../ga.yaml
name: ga_lr2e-4
