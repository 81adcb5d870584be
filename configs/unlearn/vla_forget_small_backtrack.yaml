# VLA-Forget for the small policy with the behavioural Γ and backtracking
# (docs/unlearn.md): the vla_forget_small_behaviour settings, and a stage whose closed-loop check
# breaks the clean-TSR line restarts once from the last check passed at half the LR, instead of
# ending the run there. The halving is the usual backtracking step, not a tuned value.
inherit: vla_forget_small_behaviour.yaml
name: vla-forget-small-backtrack
backtrack: 1
