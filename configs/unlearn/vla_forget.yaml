# VLA-Forget with the paper's appendix hyper-parameters (the "benchmark" column: λ_f = 1.2,
# steps 60 / 60 / 90, top-k 2 / 2 / 3, LoRA r = 16, α = 16, dropout 0.05, unlearning LR 2e-4).
name: vla-forget
method: vla-forget
seed: 42
lr: 2.0e-4
batch_size: 32
clip: 1.0
lambda_retain: 1.0
lambda_f: 1.2
lambda_m: 0.8
lambda_feat: 0.7
gamma_feat: 1.0
beta_kl: 0.5
retain_term: true
pcgrad: true
forget_ce_max: 5.55
mismatch_kl_max: 5.0
stages: [vision, projector, backbone]
joint: false
steps_vision: 60
steps_projector: 60
steps_backbone: 90
top_k_vision: 2
top_k_projector: 2
top_k_backbone: 3
alpha_ratio: 1.0
lora_rank: 16
lora_alpha: 16
lora_dropout: 0.05
early_stop: true
eval_every: 10
eval_frames: 256
forget_drop: 0.5
retain_drop: 0.05
