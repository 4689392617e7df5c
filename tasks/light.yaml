# Light seeking (paper section 3.2): 16 inputs (8 proximity, then 8 light),
# F2 = sum_t alpha*M + beta*(1 - dM) + gamma*(1 - P_ls), one lamp in the centre.
defaults:
  - _defaults
  - _self_
task: light             # the task name (tasks/NAME.yaml)
experiment: light       # light (fitness F2) | obstacle (fitness F1)
inputs: [proximity, light]  # network inputs: 8 proximity readings, then 8 light readings
generations: 50         # the paper's light runs
terminate_on_collision: false  # the episode runs its full length even after a collision
fitness:
  alpha: 0.1            # M = |M0| + |M1| in [0, 2]: move (see the note below)
  beta: 0.1             # dM = abs(|M0| - |M1|) in [0, 1]: do not turn
  gamma: 1.0            # P_ls = (min light reading - 50) / 450 in [0, 1]: be near the light
  forward_only: false   # true: M = max(M0, 0) + max(M1, 0), pay forward motion only (README)
arena:
  size: 1.0             # m, inner side of the walled square
  wall_height: 0.05     # m
  wall_thickness: 0.02  # m
  obstacles: []         # none: the lamp is the only thing in the arena
  # Lamp height 40 mm (bulb centre; the bulb is visual only): the paper's simulator has its
  # lamps in the plane of the sensors (2-D), and 40 mm keeps the light within a few degrees of
  # that plane over most of the arena (25.6 mm above the 14.4 mm sensors: 15 degrees at 10 cm)
  # while the bulb's bottom (28 mm) sits at the robot's top (30 mm), so the robot's rim meets
  # the bulb 40 mm from its centre, the closest a real bulb allows. The light model
  # (ens3_mj/sensors.py, docs/light.md) reads brighter the closer the lamp, all the way there.
  lamps:                # lamps: [x, y] m, bulb height m
    - {pos: [0.0, 0.0], height: 0.04}   # bulb centre 40 mm above the floor, visual only
  min_lamp_distance: 0.25               # start poses at least this far (m) from every lamp
variation:
  evolve_bias: false    # the paper: biases "set constant to zero ... throughout the whole evolution"
# Why alpha = beta = 0.1: with unsigned motor outputs, turning on the spot (M0 = -M1) scores as
# much M and as little dM as driving straight, so the paper's F2 pays a spinning robot too.
# With alpha = beta = 0.25 both of our first light runs (seeds 0 and 1, 50 generations) evolved
# spinners that never left their start; with 0.1 the light term dominates and seekers evolve.
