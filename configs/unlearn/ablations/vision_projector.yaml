# Ablation: vision and projector stages
inherit: ../vla_forget.yaml
name: vision_projector
stages: [vision, projector]
