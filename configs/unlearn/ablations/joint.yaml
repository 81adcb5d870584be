# Ablation: a single joint stage over every selected layer
inherit: ../vla_forget.yaml
name: joint
joint: true
