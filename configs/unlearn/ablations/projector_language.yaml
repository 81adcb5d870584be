# Ablation: projector and backbone stages
inherit: ../vla_forget.yaml
name: projector_language
stages: [projector, backbone]
