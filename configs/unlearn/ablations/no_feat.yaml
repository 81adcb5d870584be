# Ablation: lambda_feat = 0 (no perceptual preservation)
inherit: ../vla_forget.yaml
name: no_feat
lambda_feat: 0
