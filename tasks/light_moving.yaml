# Light seeking with a moving lamp: lamp 0 circles the arena centre; the robot should follow it.
defaults:
  - light
  - _self_
task: light_moving
arena:
  lamps:
    - {pos: [0.25, 0.0], height: 0.04}  # 40 mm: see tasks/light.yaml
  lamp_motion: {radius: 0.25, period: 60.0}   # m, s per revolution (26 mm/s)
  min_lamp_distance: 0.2
