# A bridge instruction slice: forget the bundled OXE bridge shard's carrot episodes
# (configs/requests/bridge_carrot.yaml), offline metrics only (bridge has no simulator).
name: bridge_carrot
sources:
  - rlds: data/bridge_sample/bridge_dataset/1.0.0
request: configs/requests/bridge_carrot.yaml
model:
  config: configs/models/bridge_small.yaml
unlearn:
  methods: [vla_forget, ga, npo]
audit:
  closed_loop: false
  traces: 0
threads: 1
