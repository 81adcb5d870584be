# Ablation: the backbone (language / action) stage only
inherit: ../vla_forget.yaml
name: language_only
stages: [backbone]
