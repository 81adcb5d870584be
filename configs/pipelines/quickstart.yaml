# The README's first command: a 600-episode tabletop benchmark generated on the spot plus the
# bundled real samples (an OXE bridge shard, the lerobot/pusht tables with the paper's injected
# instruction), the "blue" forget request, the small policy (2 epochs), embedding triage for
# inspection, VLA-Forget and the GA baseline, each audited offline and in closed loop. About
# 8 minutes on 2 cores.
name: quickstart
sources:
  - synth: tabletop
    episodes: 600
    seed: 0
  - rlds: data/bridge_sample/bridge_dataset/1.0.0
  - lerobot: data/pusht_sample
    name: lerobot/pusht
    cameras: [none]
    instruction: push the T-shaped block onto the T-shaped target
request: configs/requests/tabletop_blue.yaml
model:
  config: configs/models/small.yaml
  epochs: 2
triage:
  method: embedding
unlearn:
  methods: [vla_forget, ga]
audit:
  max_episodes: 16
  probes: 4
  bits: [8, 4]
  traces: 2
