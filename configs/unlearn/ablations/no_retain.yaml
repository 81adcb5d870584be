# Ablation: without the retain term (L_feat alone anchors)
inherit: ../vla_forget.yaml
name: no_retain
retain_term: false
