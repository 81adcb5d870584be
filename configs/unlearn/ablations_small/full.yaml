# The component ablation on the small policy (docs/unlearn.md): the frozen
# vla_forget_small settings with every stage, the row the others are compared with.
inherit: ../vla_forget_small.yaml
name: full
