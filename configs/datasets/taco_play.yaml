# TACO Play (OXE taco_play). NOT backed by a real sample here: keys follow the published OXE
# features.json (rgb_static 150x200, rgb_gripper 84x84, rel_actions_world[7]), unverified.
name: taco_play
fps: 15
action:
  keys: [steps/action/rel_actions_world]
  names: [dx, dy, dz, droll, dpitch, dyaw, gripper]
state:
  keys: [steps/observation/robot_obs]
  names: [x, y, z, roll, pitch, yaw, gripper_width, j0, j1, j2, j3, j4, j5, j6, gripper_action]
cameras:
  - {key: steps/observation/rgb_static, name: rgb_static}
  - {key: steps/observation/rgb_gripper, name: rgb_gripper}
instruction: {key: steps/observation/natural_language_instruction, is_task: true}
reward: steps/reward
gripper: {action_dim: 6, encoding: open_1_closed_minus1}
