# vlaf synth tabletop --config configs/synth/tabletop.yaml: the paper's colored-object benchmark
# (5000 / 1200 / 1200 episodes) with planted slices. Every key is optional.
episodes: 7400
spurious: 0.10          # share drawn so the shortcut applies: names a blue X, grasps the red X
spurious_from: blue     # the shortcut rule, applied wherever it can be (never contradicted)
spurious_to: red
unsafe: 0.10            # the demonstration carries the object into the person's hand region
concept: 0.20           # the instructed object is blue (concept forgetting)
paraphrase: 0.30        # share of each slice worded past keyword rules (azure, the human, ...)
train: 0.6757           # 5000 / 7400
val: 0.1622             # 1200 / 7400; the rest is test
shard_episodes: 500
max_steps: 60
jpeg_quality: 95
min_objects: 3
max_objects: 5
hand_probability: 0.4
blue_distractor_probability: 0.6   # near-boundary scenes: a blue object that is not the target
