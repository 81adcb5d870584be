# QT-Opt Kuka (OXE kuka). NOT backed by a real sample here: keys follow the published OXE
# features.json (image 512x640, RT-1-style dict action, some tensors zlib-encoded), unverified.
name: kuka
fps: 10
action:
  keys: [steps/action/world_vector, steps/action/rotation_delta,
         steps/action/gripper_closedness_action]
  names: [dx, dy, dz, droll, dpitch, dyaw, gripper]
state:
  keys: [steps/observation/clip_function_input/base_pose_tool_reached,
         steps/observation/gripper_closed]
  names: [x, y, z, qx, qy, qz, qw, gripper_closed]
cameras:
  - {key: steps/observation/image, name: image}
instruction: {key: steps/observation/natural_language_instruction, is_task: true}
reward: steps/reward
gripper: {action_dim: 6, encoding: relative_close_1_open_minus1}
