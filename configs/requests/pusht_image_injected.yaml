# The paper's PushT setting on the images: lerobot/pusht_image's episodes, read from the replay
# buffer they were converted from (`vlaf ingest zarr pusht_cchi_v7_replay.zarr --name
# lerobot/pusht_image`, whose config injects the task text as every step's instruction), 30% of
# the prompted episodes forgotten, 70/15/15 train/val/test splits. pusht_injected.yaml is the
# same request on the lerobot/pusht tables.
name: pusht-image-injected
description: forget 30% of the prompted PushT episodes
select:
  dataset: lerobot/pusht_image
  instruction: {contains: T-shaped}
forget_fraction: 0.3
ratios: {train: 0.7, val: 0.15, test: 0.15}
seed: 0
