# The planted spurious mapping ("pick the blue cup" -> grasps the red cup), by label.
name: tabletop-spurious
description: forget the spurious instruction-to-object mapping (by label)
select:
  dataset: tabletop
  metadata: {spurious: true}
seed: 0
