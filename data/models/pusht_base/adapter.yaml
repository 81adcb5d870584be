# How vlaforget feeds examples/pusht_policy's module (docs/byo-policy.md, docs/pusht.md).
dataset: lerobot/pusht_image
image: none
state: all
action: {chunk: 16, execute: 8, horizon: 300}
instruction: strings
stages:
  vision: [observation_encoder]
  projector: [projector]
  backbone: [action_head]
