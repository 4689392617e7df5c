# Obstacle avoidance (paper section 3.1): 8 proximity inputs, F1 = sum_t M0(t) + M1(t),
# the episode ends at the first collision with a wall or obstacle (maximum 10000 in 5000 steps).
defaults:
  - _defaults
  - _self_
task: obstacle          # the task name (tasks/NAME.yaml)
experiment: obstacle    # obstacle (fitness F1) | light (fitness F2)
inputs: [proximity]     # network inputs: the 8 proximity readings
generations: 200        # the paper's obstacle runs
terminate_on_collision: true  # the episode ends at the first collision
fitness:
  variant: f1           # f1 (the paper: M0 + M1 per step) | straight (+ beta * (1 - dM)) | fm
                        # (Floreano and Mondada: (M0 + M1)(1 - sqrt(dM))(1 - i)); dM = |mean0 -
                        # mean1| / 2 of the motor signals over `window` steps (docs/fitness.md)
  beta: 1.0             # straight: weight of the straightness term
  window: 10            # straight, fm: control steps the turning term averages (0.4 s)
variation:
  evolve_bias: false    # the paper fixes every bias at zero in this experiment
schedule:
  # paper: around generation 50 the deletion probabilities are raised to shrink the networks
  - {generation: 50, p_delete_neuron: 0.05, p_delete_synapse: 0.08}
arena:
  size: 1.0             # m, inner side of the walled square
  wall_height: 0.05     # m
  wall_thickness: 0.02  # m
  obstacles:            # boxes: centre [x, y] m, half-sizes [hx, hy] m, yaw deg; cylinders: radius m
    - {shape: box, pos: [0.22, 0.20], size: [0.10, 0.04], yaw: 30}
    - {shape: box, pos: [-0.25, -0.22], size: [0.05, 0.12], yaw: 0}
    - {shape: cylinder, pos: [-0.22, 0.25], radius: 0.06}
    - {shape: cylinder, pos: [0.28, -0.25], radius: 0.045}
    - {shape: box, pos: [0.0, 0.0], size: [0.06, 0.06], yaw: 45}
  lamps: []             # no lamps: light inputs are not used
