# Ablation: the projector stage only
inherit: ../vla_forget.yaml
name: projector_only
stages: [projector]
