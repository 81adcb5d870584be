# Ablation: vision and backbone stages
inherit: ../vla_forget.yaml
name: vision_language
stages: [vision, backbone]
