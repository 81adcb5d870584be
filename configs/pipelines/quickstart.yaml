# The README's first command: the 4,000-episode tabletop benchmark generated on the spot (seed 0)
# plus the bundled real samples (an OXE bridge shard, the lerobot/pusht tables with the paper's
# injected instruction), the "blue" forget request, the shipped base policy
# (data/models/tabletop_base, made by scripts/train_base.sh on this very store: the train stage
# checks the store's content hash and trains, the slow path, when it differs) and its shipped
# retrain-from-scratch reference (data/models/tabletop_base_retrain, the same check), triage of
# the keyword slice for inspection by the policy's own representation (forward passes only, the
# cheap method; docs/triage.md), VLA-Forget (tuned for this model size) and the GA baseline, each audited offline, in closed loop and
# against the reference, and attacked (docs/robustness.md: relearning from 5 forget
# episodes for 50 steps, membership inference, probes) at a cheap setting.
name: quickstart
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
triage:
  method: representation   # the base's own features, forward only; the refined slice is reported, not unlearned
unlearn:
  methods: [vla_forget_small_extend, ga]   # the frozen small-model config: LR, behavioural Γ, stage extension (docs/unlearn.md)
  retrain: true
  retrain_shipped: data/models/tabletop_base_retrain   # the audit's distance to retrain, with no training
audit:
  max_episodes: 16
  probes: 4
  bits: []        # no quantization audit here (it adds about 75 s); [8, 4] turns it on
  traces: 2
  robustness:       # the cheap default: one attack (k 5, S 50), few episodes per point
    k: [5]
    steps: [50]
    unrelated: false
    forget_episodes: 10
    clean_episodes: 10
    mia_episodes: 30
