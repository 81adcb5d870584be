# Ablation: lambda_f = 2.0
inherit: ../vla_forget.yaml
name: lambda_f_2.0
lambda_f: 2.0
