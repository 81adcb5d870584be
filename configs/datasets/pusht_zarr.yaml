# Diffusion Policy's PushT replay buffer, pusht_cchi_v7_replay.zarr: the 206 human demonstrations
# lerobot/pusht and lerobot/pusht_image were converted from. Backed by the real file
# (../shared/data/pusht_zarr/); `vlaf ingest zarr` on it gives the same actions, agent states and
# episode boundaries as `vlaf ingest lerobot` on lerobot/pusht (tests/zarr_test.cc).
format: zarr
name: pusht_cchi_v7_replay
aliases: [pusht_zarr, pusht]
fps: 10
episode_ends: meta/episode_ends
action: {keys: [data/action], names: [x, y]}
# data/state is agent x, agent y, block x, block y, block angle (wrapped to [0, 2pi)): gym-pusht's
# `state` observation, which the shipped PushT policy reads. Its first two columns are lerobot's
# observation.state; a policy with proprio_dim 2 reads only those.
state: {keys: [data/state], names: [agent_x, agent_y, block_x, block_y, block_angle]}
cameras:
  - {key: data/img, name: observation.image}
task_text: Push the T-shaped block onto the T-shaped target.
# The whole first state, so a simulator can reset to the recorded start of each episode.
episode_fields:
  - {key: data/state, name: initial_state}
