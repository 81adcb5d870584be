# Ablation: the vision stage only
inherit: ../vla_forget.yaml
name: vision_only
stages: [vision]
