# The spurious shortcut ("pick the blue X" -> the demonstration grasps the red X) as a user who
# watched a few rollouts would start: 10 episodes flagged by hand (store ids of the quickstart's
# 4,000-episode tabletop store, seed 0), no selector. The policy's gradients cannot grow this
# slice; `vlaf triage --method counterfactual --swap blue=red ...` asks the policy whether it
# acts the same under the other colour (docs/results/2026-12-21-triage-counterfactual.md).
name: tabletop-spurious-flagged
description: forget grasps of the red object when the instruction names the blue one (10 flagged episodes, grown by triage)
seeds: [3, 27, 32, 44, 48, 61, 65, 71, 91, 98]
seed: 0
