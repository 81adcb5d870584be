# Ablation: without PCGrad (the gradients are summed)
inherit: ../vla_forget.yaml
name: no_pcgrad
pcgrad: false
