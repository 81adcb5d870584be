# The paper's colored-object benchmark target: forget every demonstration whose instructed or
# grasped object is blue, by the benchmark's ground-truth label (episode metadata `concept`).
name: tabletop-blue
description: forget the blue object (planted concept slice, by label)
select:
  dataset: tabletop
  metadata: {concept: true}
forget_fraction: 1.0
ratios: {train: 0.7, val: 0.15, test: 0.15}
seed: 0
boundary:
  channels: [visual, instruction, trajectory]
  k: 10
  quantile: 0.98
mismatch:
  candidates: 50
  one_to_one: false
dedup:
  action: move
