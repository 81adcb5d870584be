# The tuning sweep on the small base (docs/unlearn.md): the paper's settings.
inherit: ../vla_forget.yaml
name: vf_lr2e-4
