# Sharpness-aware forgetting with the relearn check, and a membership check before it may stop:
# the min-k% attack's AUC of forget train against val forget episodes at most 0.55, PrivLeak
# +0.1 against a reference that reads 0.5 (set from that arithmetic, not tuned on a run).
inherit: vla_forget_small_sam.yaml
name: vla-forget-small-membership
membership_check_auc: 0.55
