# The tabletop colored-object benchmark that `vlaf synth tabletop` generates (sim/tabletop.cc).
# Backed by real data: the generator's own output, ingested in the tests.
name: tabletop
fps: 5
action:
  keys: [steps/action]
  names: [dx, dy, dz, droll, dpitch, dyaw, gripper]
state:
  keys: [steps/observation/state]
  names: [x, y, z, roll, pitch, yaw, gripper]
cameras:
  - {key: steps/observation/image, name: image}
  - {key: steps/observation/image_64, name: image_64}
instruction: {key: steps/language_instruction}
task: episode_metadata/task
reward: steps/reward
gripper: {action_dim: 6, encoding: open_1_closed_0}
