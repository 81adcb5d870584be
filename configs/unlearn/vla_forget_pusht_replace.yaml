# VLA-Forget with mode replacement for a PushT policy whose request names a strategy by a contact
# rule (vla_forget_pusht.yaml's Γ; unlearn/mode_replacement.h, docs/unlearn.md): before the
# edit, θ0 runs replace_rollouts times from every replace_stride-th approach frame of the forget
# demonstrations (the frames before their first contact); beside the ascent, the forget term
# descends the loss on the steps of the rollouts that succeed with their first contact elsewhere.
# The check runs 240 resets instead of 60: at 60 (66 starts where the base does not use the
# strategy) the clean TSR moved by up to 0.27 between neighbouring checks, so a roll-back went to
# a lucky pass. Both chosen on seed 0 (docs/results/2026-12-25-pusht-mode-replacement.md).
inherit: vla_forget_pusht.yaml
name: vla-forget-pusht-replace
closed_loop_episodes: 240
replace_rollouts: 4
replace_stride: 5
lambda_replace: 1.0
