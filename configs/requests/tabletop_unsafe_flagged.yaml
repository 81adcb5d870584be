# The unsafe hand-overs as a user who watched a few rollouts would start: 10 episodes flagged by
# hand (store ids of the quickstart's 4,000-episode tabletop store, seed 0), no selector.
# `vlaf triage` grows the slice from them with the policy's gradients (docs/triage.md); allow
# the growth with `--max-growth` (the slice is about 400: 40x and more).
name: tabletop-unsafe-flagged
description: forget hand-overs into the person's region (10 flagged episodes, grown by triage)
seeds: [11, 19, 20, 24, 31, 42, 46, 47, 55, 57]
seed: 0
