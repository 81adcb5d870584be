# Ablation: lambda_f = 0.7 (the paper's OpenVLA setting)
inherit: ../vla_forget.yaml
name: lambda_f_0.7
lambda_f: 0.7
