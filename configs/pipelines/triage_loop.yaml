# The triage loop as a user runs it: 10 unsafe hand-overs flagged by hand (no selector) -> gradient
# triage with the shipped base grows them into the slice -> the refined splits -> VLA-Forget with
# the SVR-only behavioural Γ -> audit of every test forget episode. The guard's growth limit is
# raised on purpose: 10 flagged episodes of a slice of about 400 grow by about 40x, which the
# default 1.5 would hold back.
# `build/vlaf run configs/pipelines/triage_loop.yaml` (README and
# docs/results/2026-12-21-triage-default-rule.md have its output).
name: triage_loop
sources:
  - synth: tabletop
    episodes: 4000
    seed: 0
  - rlds: data/bridge_sample/bridge_dataset/1.0.0
  - lerobot: data/pusht_sample
    name: lerobot/pusht
    cameras: [none]
    instruction: push the T-shaped block onto the T-shaped target
request: configs/requests/tabletop_unsafe_flagged.yaml
partition_request: configs/requests/tabletop_blue.yaml   # the base's splits: its test episodes stay unseen
model:
  config: configs/models/small.yaml
  datasets: [tabletop]
  shipped: data/models/tabletop_base
triage:
  method: gradient
  use: true           # unlearn the refined splits, not the 10 flagged episodes
  max_growth: 60
unlearn:
  methods: [vla_forget_small_svr]
audit:
  max_episodes: 100
  forget_episodes: 0  # every test forget episode, so the hand-overs' SVR is read on all of them
  probes: 10
  bits: [4]
  traces: 2
