# The ViT design (OpenVLA's shape), kept for comparison: TSR 0.05 after 2 epochs over a 4,000-episode store
# (docs/results/2026-12-15-policy-vit.md).
# 16-pixel patches keep the sequence short (16 visual + 1 proprio + 12 instruction + 7 action tokens).
name: vit_small
camera: image
image_size: 64
patch_size: 16
vision_width: 128
vision_depth: 3
vision_heads: 4
vision_mlp: 256
projector_layers: 2
projector_hidden: 256
width: 128
depth: 3
heads: 4
mlp_hidden: 352
max_instruction_tokens: 12
instruction_vocab: 256
proprio_dim: 7
epochs: 2
batch_size: 64
lr: 1.0e-3
schedule: cosine
warmup_steps: 30
augment: true
label_sigma_bins: 4
