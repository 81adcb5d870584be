# Ablation: unlearning LR 5e-4
inherit: ../vla_forget.yaml
name: lr_5e-4
lr: 5.0e-4
