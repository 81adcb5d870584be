# Ablation: early stopping disabled (every stage runs its full budget)
inherit: ../vla_forget.yaml
name: no_early_stop
early_stop: false
