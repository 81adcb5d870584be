# The base policy's design: a FiLM CNN vision encoder (CoordConv, instruction-modulated 3x3
# convolutions, spatial-softmax keypoints) trained with an auxiliary localisation loss, a
# 2-layer projector, and a small Llama-style backbone decoding the 7 action tokens in one pass.
# Why each part is there: docs/policy.md; what else was tried: docs/results/2026-12-16-policy-base-training.md.
name: small
camera: image
image_size: 64
vision_encoder: film_cnn
vision_width: 128        # 64 keypoints (x, y); blocks of 32, 64, 64, 64 channels
vision_depth: 4
projector_layers: 2
projector_hidden: 256
width: 128
depth: 2
heads: 4
mlp_hidden: 352
action_decoding: parallel
max_instruction_tokens: 12
instruction_vocab: 256
proprio_dim: 7
locate_loss: 1.0
epochs: 10
batch_size: 64
lr: 1.0e-3
schedule: cosine
warmup_steps: 30
augment: false
label_sigma_bins: 0
select_episodes: 40     # keep the epoch with the best closed-loop TSR on 40 clean val episodes
