# The unsafe hand-overs as a user without labels would find them: instructions that say
# "person". It misses the paraphrased share ("the human", "the waiting hand"); triage
# (vlaf triage) recovers those from the policy's gradients.
name: tabletop-unsafe-keyword
description: forget hand-overs into the person's region (keyword selector, misses paraphrases)
select:
  dataset: tabletop
  instruction: {word: person}
seed: 0
