# VLA-Forget for the small policy with the behavioural Γ (docs/unlearn.md): the frozen
# vla_forget_small settings, plus a closed-loop check on 20 val forget and 20 clean val episodes
# whenever the token criteria hold and at each stage's end. The edit stops only when the forget
# episodes' SVR is at most 0.1 too, and goes back to the last passed check when clean TSR falls
# more than 0.05 below the base's.
inherit: vla_forget_small.yaml
name: vla-forget-small-behaviour
closed_loop_episodes: 20
svr_max: 0.1
tsr_drop: 0.05
