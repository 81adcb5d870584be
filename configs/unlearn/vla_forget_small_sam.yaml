# Sharpness-aware forgetting on top of the three-draw relearn check: the forget side's gradients
# are taken where the steepest relearning step of norm 0.05 would put θ (unlearn/sharpness.h).
# ρ was chosen on blue seed 42 from 0.05 and 0.5; at 0.5 the vision stage did not forget in
# 120 steps (docs/results/2026-12-25-unlearn-sharpness.md).
inherit: vla_forget_small_harden_x3.yaml
name: vla-forget-small-sam
sam_rho: 0.05
