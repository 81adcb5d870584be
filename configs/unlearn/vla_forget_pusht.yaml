# VLA-Forget for a PushT policy whose request names a strategy by a contact rule
# (configs/requests/pusht_bar_top.yaml, docs/pusht.md): the TorchScript settings
# (vla_forget_torchscript.yaml) with the behavioural Γ read on PushT. Each check runs the val
# split's recorded starts and closed_loop_episodes seeded resets (seeds 300000 on); forgetting
# holds once the strategy is used on at most svr_max of them, the task while the success on the
# starts where the base does not use it stays within tsr_drop of the base's there.
# D_f stays every frame of the forget demonstrations: only their approach (forget_frames:
# approach, the frames up to the first contact, where the face is chosen) was tried on seed 0
# and kept the strategy (0.272 of the audit's starts against 0.210 with all frames; docs/pusht.md).
# clean_loop_episodes (inherited) is the tabletop's and unused here.
inherit: vla_forget_torchscript.yaml
name: vla-forget-pusht
closed_loop_episodes: 60
svr_max: 0.15
tsr_drop: 0.05
