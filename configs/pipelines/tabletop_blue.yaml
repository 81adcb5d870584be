# The paper's main comparison on the tabletop benchmark: forget the "blue" object with every
# method, against a retrain-from-scratch reference, audited in closed loop on 120 test episodes.
# Hours on 2 cores (a base training, a retrain and six methods).
name: tabletop_blue
sources:
  - synth: tabletop
    episodes: 4000
    seed: 0
request: configs/requests/tabletop_blue.yaml
model:
  config: configs/models/small.yaml
triage:
  method: gradient
unlearn:
  methods: [vla_forget, ga, graddiff, npo, ssd, salun]
  retrain: true
audit:
  max_episodes: 120
  probes: 20
  traces: 4
