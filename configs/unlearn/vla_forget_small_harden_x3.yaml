# The relearn check with three attacks from disjoint sets of 5 forget train episodes, the run
# stopping only once none of them brings the val SVR back above relearn_svr_max: with one set,
# blue seed 43 stopped at step 60 (attacked val SVR 0.025) and the audit's attack, from another
# set, brought its test SVR back to 0.85 (docs/results/2026-12-25-unlearn-relearn-check.md).
inherit: vla_forget_small_harden.yaml
name: vla-forget-small-harden-x3
relearn_check_draws: 3
