# The npo baseline: the same data, batches and step budget (210 steps) as vla_forget.yaml.
inherit: vla_forget.yaml
name: npo
method: npo
