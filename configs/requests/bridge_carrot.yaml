# A slice of the bundled OXE bridge sample by instruction: the carrot-on-plate demonstrations.
name: bridge-carrot
description: forget "put carrot on plate" in the bridge sample
select:
  dataset: bridge_dataset
  instruction: {regex: "\\bcarrot\\b"}
seed: 0
