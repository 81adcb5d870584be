# The tuning sweep: unlearning LR 1e-3.
inherit: ../vla_forget.yaml
name: vf_lr1e-3
lr: 1.0e-3
