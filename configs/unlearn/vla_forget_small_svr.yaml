# VLA-Forget for the small policy with the behavioural Γ judging forgetting by closed-loop SVR
# alone (docs/results/2026-12-20-unlearn-svr-gamma.md): the vla_forget_small_extend settings, with
#  - svr_forget: the forget token criterion (accuracy halved) no longer gates. A correct edit of
#    this policy does not halve it (the gripper token stays right), so under it stages that had
#    already reached val SVR 0 kept editing and over-edited (unsafe seed 46: -26 TSR points).
#  - the loop checked at every probe round (every 10 steps) instead of only at stage ends, and
#    the run stops at the first check within svr_max; svr_max 0.05 (at most 2 of 40 val forget
#    episodes) leaves room between the val check and the test split's 0.1.
#  - the TSR line on 60 clean val episodes instead of 20 (one episode: 1.7 points, not 5).
# Made after the extended config's 5-seed results on all three requests (not frozen on one
# request before seeing the others): it is reported as such.
inherit: vla_forget_small_extend.yaml
name: vla-forget-small-svr
svr_forget: true
closed_loop_episodes: 40
clean_loop_episodes: 60
svr_max: 0.05
