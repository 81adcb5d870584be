# The blue target as a user without labels would write it: instructions that say "blue". It
# misses the paraphrased share ("azure", "navy", "cobalt", "sapphire") and demonstrations that
# grasp a blue object they were not asked for; triage (vlaf triage) recovers those.
name: tabletop-blue-keyword
description: forget the blue object (keyword selector, misses paraphrases)
select:
  dataset: tabletop
  instruction: {word: blue}
seed: 0
