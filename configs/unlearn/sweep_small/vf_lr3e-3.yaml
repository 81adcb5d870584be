# The tuning sweep: unlearning LR 3e-3.
inherit: ../vla_forget.yaml
name: vf_lr3e-3
lr: 3.0e-3
