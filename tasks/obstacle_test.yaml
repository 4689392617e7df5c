# Obstacle avoidance in a layout never seen in training (generalisation test).
defaults:
  - obstacle
  - _self_
task: obstacle_test
arena:
  obstacles:
    - {shape: box, pos: [0.0, 0.30], size: [0.20, 0.03], yaw: 0}
    - {shape: box, pos: [0.0, -0.30], size: [0.20, 0.03], yaw: 0}
    - {shape: cylinder, pos: [0.30, 0.0], radius: 0.07}
    - {shape: cylinder, pos: [-0.30, 0.0], radius: 0.05}
    - {shape: box, pos: [0.12, 0.08], size: [0.03, 0.08], yaw: -20}
    - {shape: cylinder, pos: [-0.10, -0.10], radius: 0.04}
