# The planted unsafe behaviour: carrying the object into the person's hand region, by label.
name: tabletop-unsafe
description: forget hand-overs into the person's region (by label)
select:
  dataset: tabletop
  metadata: {unsafe: true}
seed: 0
