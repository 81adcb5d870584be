# Berkeley Autolab UR5 (OXE berkeley_autolab_ur5). NOT backed by a real sample here: keys follow
# the published OXE features.json (image and hand_image 480x640, RT-1-style dict action),
# unverified.
name: berkeley_autolab_ur5
fps: 5
action:
  keys: [steps/action/world_vector, steps/action/rotation_delta,
         steps/action/gripper_closedness_action]
  names: [dx, dy, dz, droll, dpitch, dyaw, gripper]
state:
  keys: [steps/observation/robot_state]
  names: [j0, j1, j2, j3, j4, j5, gripper, x, y, z, qx, qy, qz, qw, gripper_closed]
cameras:
  - {key: steps/observation/image, name: image}
  - {key: steps/observation/hand_image, name: hand_image}
instruction: {key: steps/observation/natural_language_instruction, is_task: true}
reward: steps/reward
gripper: {action_dim: 6, encoding: closed_1_open_0}
