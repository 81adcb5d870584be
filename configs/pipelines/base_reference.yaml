# The retrain-from-scratch reference alone, on the shipped base (data/models/tabletop_base): the
# same store and splits as base.yaml, the base's recipe and tokenizer on the retain side, the kept
# epoch chosen by configs/models/small.yaml's rule. `scripts/train_base.sh
# configs/pipelines/base_reference.yaml` runs it and copies the reference to
# data/models/tabletop_base_retrain; about 50 minutes on 2 cores.
name: base_reference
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
  shipped: data/models/tabletop_base
unlearn:
  methods: []
  retrain: true
audit:
  max_episodes: 150
  probes: 20
  traces: 4
