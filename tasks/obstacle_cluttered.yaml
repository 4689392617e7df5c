# Obstacle avoidance in a cluttered arena: 18 small bricks (6 x 3 cm) scattered over the 1 m
# square, at least 15 cm apart (centres), like the example worlds of the paper's simulator.
# A factor of the study (python -m ens3_mj.study): does clutter make exploration pay?
defaults:
  - obstacle
  - _self_
task: obstacle_cluttered
arena:
  obstacles:            # placed once with numpy's default_rng(12), then written down here
    - {shape: box, pos: [-0.20, 0.36], size: [0.03, 0.015], yaw: 0}
    - {shape: box, pos: [-0.26, -0.12], size: [0.03, 0.015], yaw: 30}
    - {shape: box, pos: [-0.22, 0.14], size: [0.03, 0.015], yaw: 120}
    - {shape: box, pos: [0.32, 0.29], size: [0.03, 0.015], yaw: 0}
    - {shape: box, pos: [-0.40, 0.03], size: [0.03, 0.015], yaw: 60}
    - {shape: box, pos: [-0.04, -0.03], size: [0.03, 0.015], yaw: 120}
    - {shape: box, pos: [0.14, 0.36], size: [0.03, 0.015], yaw: 60}
    - {shape: box, pos: [0.30, -0.35], size: [0.03, 0.015], yaw: 150}
    - {shape: box, pos: [0.35, 0.12], size: [0.03, 0.015], yaw: 30}
    - {shape: box, pos: [-0.07, -0.22], size: [0.03, 0.015], yaw: 135}
    - {shape: box, pos: [-0.24, -0.29], size: [0.03, 0.015], yaw: 135}
    - {shape: box, pos: [0.18, 0.08], size: [0.03, 0.015], yaw: 90}
    - {shape: box, pos: [0.32, -0.17], size: [0.03, 0.015], yaw: 150}
    - {shape: box, pos: [-0.02, 0.24], size: [0.03, 0.015], yaw: 135}
    - {shape: box, pos: [-0.37, 0.35], size: [0.03, 0.015], yaw: 60}
    - {shape: box, pos: [-0.39, -0.30], size: [0.03, 0.015], yaw: 60}
    - {shape: box, pos: [0.16, -0.08], size: [0.03, 0.015], yaw: 150}
    - {shape: box, pos: [0.14, -0.37], size: [0.03, 0.015], yaw: 30}
