# Language Table (OXE language_table). NOT backed by a real sample here: keys follow the
# published OXE features.json (rgb 360x640, 2-D action, instruction as int32[512] UTF-8 code
# units), unverified. No gripper.
name: language_table
fps: 10
action:
  keys: [steps/action]
  names: [dx, dy]
state:
  keys: [steps/observation/effector_translation]
  names: [x, y]
cameras:
  - {key: steps/observation/rgb, name: rgb}
instruction: {key: steps/observation/instruction, encoding: codepoints, is_task: true}
reward: steps/reward
