# Ablation: unlearning LR 1e-4
inherit: ../vla_forget.yaml
name: lr_1e-4
lr: 1.0e-4
