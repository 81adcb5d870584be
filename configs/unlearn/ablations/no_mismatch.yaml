# Ablation: lambda_m = 0 (no mismatch term)
inherit: ../vla_forget.yaml
name: no_mismatch
lambda_m: 0
