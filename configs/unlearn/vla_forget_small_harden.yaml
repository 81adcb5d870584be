# VLA-Forget for the small policy, judged forgotten only when the behaviour stays gone under a
# relearning attack: the vla_forget_small_svr settings, and a check whose val SVR is within
# svr_max also fine-tunes a merged copy of θ for relearn_check_steps AdamW steps (LR 1e-3, half
# retain frames: the robustness audit's default attack) on relearn_check_k of the forget train
# episodes; the run stops only once that copy's SVR on the Γ's 40 val forget episodes is at most
# relearn_svr_max. The SVR-only edit stops after 50-70 steps and the audit's attack brings
# blue back to SVR 0.73-0.85 (docs/results/2026-12-24-unlearn-robustness.md).
inherit: vla_forget_small_svr.yaml
name: vla-forget-small-harden
relearn_check_steps: 50
relearn_check_k: 5
relearn_svr_max: 0.25
