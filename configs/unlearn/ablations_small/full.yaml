# The component ablation on the small policy (docs/results/2026-12-20-unlearn-ablation.md): the frozen
# vla_forget_small settings with every stage, the row the others are compared with.
inherit: ../vla_forget_small.yaml
name: full
