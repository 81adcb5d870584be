# VLA-Forget for the small policy with the behavioural Γ, backtracking and stage extension
# (docs/results/2026-12-18-unlearn-five-seeds.md): the vla_forget_small_backtrack settings, and a stage whose end
# check keeps the task but has not yet forgotten goes on for up to two more budgets of its steps
# before the next stage. Chosen on the "blue" request, where over 5 seeds the projector stage
# broke clean TSR at the paper's LR and at half of it while the vision stage, where it had not
# yet forgotten, had left the task intact.
inherit: vla_forget_small_backtrack.yaml
name: vla-forget-small-extend
extend: 2
