# Light seeking with two lamps: the robot should go to the lamp closest in front of it.
defaults:
  - light
  - _self_
task: light_two
arena:
  lamps:
    - {pos: [-0.25, 0.0], height: 0.04}  # 40 mm: see tasks/light.yaml
    - {pos: [0.25, 0.0], height: 0.04}
  min_lamp_distance: 0.2
