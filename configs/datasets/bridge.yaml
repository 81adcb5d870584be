# BridgeData (OXE "bridge"; "bridge_dataset" in Octo's debug sample).
# Backed by a real sample: ../shared/data/octo_bridge_debug (data/bridge_sample in this repo).
name: bridge_dataset
aliases: [bridge, bridge_oxe]
fps: 5
action:
  keys: [steps/action]
  names: [dx, dy, dz, droll, dpitch, dyaw, gripper]
state:
  keys: [steps/observation/state]
  names: [x, y, z, roll, pitch, yaw, gripper]
cameras:
  - {key: steps/observation/image_0, name: image_0}
  - {key: steps/observation/image_1, name: image_1}
  - {key: steps/observation/image_2, name: image_2}
  - {key: steps/observation/image_3, name: image_3}
instruction: {key: steps/language_instruction, is_task: true}
reward: steps/reward
gripper: {action_dim: 6, encoding: open_1_closed_0}
