# The quickstart default: trains on the quickstart tabletop benchmark in minutes on 2 CPU cores.
# 16-pixel patches keep the sequence short (16 visual + 12 instruction + 7 action tokens).
name: small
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
epochs: 8
batch_size: 64
lr: 1.0e-3
schedule: cosine
warmup_steps: 30
augment: true
label_sigma_bins: 4
