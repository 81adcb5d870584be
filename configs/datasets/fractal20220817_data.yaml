# RT-1 (Google's fractal20220817_data). NOT backed by a real sample here: keys and shapes follow
# the published OXE features.json (image 256x320 JPEG, dict action, relative gripper), unverified.
name: fractal20220817_data
aliases: [rt1, fractal]
fps: 3
action:
  keys: [steps/action/world_vector, steps/action/rotation_delta,
         steps/action/gripper_closedness_action]
  names: [dx, dy, dz, droll, dpitch, dyaw, gripper]
state:
  keys: [steps/observation/base_pose_tool_reached, steps/observation/gripper_closed]
  names: [x, y, z, qx, qy, qz, qw, gripper_closed]
cameras:
  - {key: steps/observation/image, name: image}
instruction: {key: steps/observation/natural_language_instruction, is_task: true}
reward: steps/reward
gripper: {action_dim: 6, encoding: relative_close_1_open_minus1}
