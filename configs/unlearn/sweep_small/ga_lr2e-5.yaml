# The tuning sweep: GA at a tenth of the paper's LR.
inherit: ../ga.yaml
name: ga_lr2e-5
lr: 2.0e-5
