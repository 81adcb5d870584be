# How vlaforget feeds examples/pytorch_policy's module (docs/byo-policy.md).
dataset: tabletop
camera: image
image: {size: 96, layout: nhwc_uint8, channels: rgb}
state: all
action: {chunk: 4, execute: 2, horizon: 60}
instruction: strings
