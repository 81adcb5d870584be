# Jaco Play (OXE jaco_play). NOT backed by a real sample here: keys follow the published OXE
# features.json (image and image_wrist 224x224, world_vector + gripper action), unverified.
name: jaco_play
fps: 10
action:
  keys: [steps/action/world_vector, steps/action/gripper_closedness_action]
  names: [dx, dy, dz, gripper]
state:
  keys: [steps/observation/end_effector_cartesian_pos]
  names: [x, y, z, qx, qy, qz, qw]
cameras:
  - {key: steps/observation/image, name: image}
  - {key: steps/observation/image_wrist, name: image_wrist}
instruction: {key: steps/observation/natural_language_instruction, is_task: true}
reward: steps/reward
gripper: {action_dim: 3, encoding: closed_1_open_minus1}
