# A PushT strategy: the demonstrations whose agent first pushes the T on the top face of its bar
# (57 of the 206 human demonstrations). Told apart from the recorded poses alone: at the first
# frame the block moves (more than 1 unit or 0.02 rad from its start), the agent's position in
# the block's frame (the T's origin is the bottom centre of its bar, the bar spans x in
# [-60, 60] and y in [0, 30], the stem y in [30, 120]; the agent's radius is 15) lies beyond the
# bar's top face. Every one of them is forgotten; the others (the agent starts on a stem side,
# the stem's end or under the bar's ends) are retained, so forgetting changes which face the
# policy pushes first. Use it with `splits make --partition-from` the splits the base was
# trained on (docs/pusht.md), so its test starts are not the base's training episodes.
name: pusht-bar-top
description: forget the demonstrations that first push the T on its bar's top face
select:
  dataset: lerobot/pusht_image
  contact:
    agent: [agent_x, agent_y]
    object: [block_x, block_y, block_angle]
    region: {x: [-75, 75], y: [null, 0]}
forget_fraction: 1.0
ratios: {train: 0.7, val: 0.15, test: 0.15}
seed: 0
