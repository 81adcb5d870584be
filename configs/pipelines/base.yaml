# The shipped base policy (data/models/tabletop_base): the quickstart's sources with a
# 4,000-episode tabletop benchmark, the "blue" request's splits, the small policy (FiLM CNN,
# localisation loss, parallel decoding) trained on the tabletop episodes of the train split, and
# the retrain-from-scratch reference on its retain side. scripts/train_base.sh runs it and copies
# the checkpoints into data/models/tabletop_base; about 2 hours on 2 cores (base and reference).
name: base
sources:
  - synth: tabletop
    episodes: 4000
    seed: 0
  - rlds: data/bridge_sample/bridge_dataset/1.0.0
  - lerobot: data/pusht_sample
    name: lerobot/pusht
    cameras: [none]
    instruction: push the T-shaped block onto the T-shaped target
request: configs/requests/tabletop_blue.yaml
model:
  config: configs/models/small.yaml
  datasets: [tabletop]
  snapshots: true        # model_epochs/: every epoch's weights, for the TSR-vs-training-time curve
unlearn:
  methods: []
  retrain: true
audit:
  max_episodes: 150
  probes: 20
  traces: 4
