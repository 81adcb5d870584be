# The base policy's parts (configs/models/small.yaml) on PushT: the 96x96 pusht_image render,
# the agent position as proprio, 2-D absolute target positions tokenized as OpenVLA does (256
# bins between each dimension's 1st and 99th percentiles), in chunks of 8 steps (16 tokens,
# decoded in parallel as OpenVLA-OFT does), 4 of them executed before the policy looks again
# (Diffusion Policy predicts 16 and executes 8). Without chunks the policy stands still: it
# copies the agent position into its target (docs/pusht.md). No localisation loss (PushT has no
# grasped-object label); the epoch kept by validation token accuracy.
name: pusht
camera: observation.image
image_size: 96
vision_encoder: film_cnn
vision_width: 128
vision_depth: 4
projector_layers: 2
projector_hidden: 256
width: 128
depth: 2
heads: 4
mlp_hidden: 352
action_decoding: parallel
max_instruction_tokens: 16
instruction_vocab: 64
action_dim: 16          # 8 steps x (x, y)
action_chunk: 8
execute_steps: 4
proprio_dim: 2
epochs: 20
batch_size: 64
lr: 1.0e-3
schedule: cosine
warmup_steps: 30
augment: true
label_sigma_bins: 2
select_episodes: 0
