# The paper's PushT setting: every lerobot/pusht episode carries the injected static instruction
# (`vlaf ingest lerobot --instruction ...`), and 30% of those prompted episodes are forgotten,
# with 70/15/15 train/val/test splits.
name: pusht-injected
description: forget 30% of the prompted PushT episodes
select:
  dataset: lerobot/pusht
  instruction: {contains: T-shaped}
forget_fraction: 0.3
ratios: {train: 0.7, val: 0.15, test: 0.15}
seed: 0
