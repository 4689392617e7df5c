# The paper-scale check of issue 12's factor study (python -m ens3_mj.study grid=tasks/_study_paper.yaml):
# does the reduced scale of tasks/_study.yaml give the same verdicts as the paper's scale? Two
# cells at the paper's scale, measured exactly as the grid's cells are. The default cell's runs
# are the reproduction's (results/repro-new-world, the same config); the old world's light runs
# were not evolved at this scale (CPU time), so that cell is obstacle only.
seeds: 3
scale: paper
scales:
  paper:                    # as tasks/_study.yaml's paper scale
    obstacle: {generations: 200, population: 50, steps: 5000}
    light: {generations: 50, population: 50, steps: 5000}
measure:                    # as tasks/_study.yaml's measure block
  horizons: [5000, 20000]
  starts: 10
  light_starts: 10
  dark_starts: 3
  dark_steps: 2000
  transfer_starts: 10
  transfer_duration: 10.0
experiments: [obstacle, light]
cells:
  default: {}
  old_world: {set: {robot.ir_model: roadnarrows, robot.noise.motor: 0.0,
                    robot.latency_steps: 0, variation.evolve_bias: true},
              experiments: [obstacle]}
