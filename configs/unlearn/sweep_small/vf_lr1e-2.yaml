# The tuning sweep: unlearning LR 1e-2.
inherit: ../vla_forget.yaml
name: vf_lr1e-2
lr: 1.0e-2
