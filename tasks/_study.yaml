# The factor study of issue 12 (python -m ens3_mj.study): which part of the world, and which
# choice of the algorithm, moves the paper's claims. Data, not code: every cell is a set of
# config overrides (the keys of tasks/*.yaml) on the default world; the study refuses a key
# the tasks do not have. Override from the command line: scale=paper seeds=5 cells=default,latency_1
seeds: 3
scale: reduced
scales:                     # evolution per experiment; `measure` overrides the block below
  tiny:                     # a pipeline check (tests): its numbers say nothing
    obstacle: {generations: 3, population: 6, steps: 100}
    light: {generations: 3, population: 6, steps: 100}
    measure: {horizons: [100, 300], starts: 2, light_starts: 2, dark_starts: 2,
              dark_steps: 200, transfer_starts: 2, transfer_duration: 1.0}
  reduced:                  # issue 12's crude pre-test scale, for the whole grid
    obstacle: {generations: 80, population: 40, steps: 2000}
    light: {generations: 50, population: 40, steps: 2000}
  paper:                    # the paper's scale (REPRODUCTION.md)
    obstacle: {generations: 200, population: 50, steps: 5000}
    light: {generations: 50, population: 50, steps: 5000}
measure:                    # how each run's last best is measured (claims 1, 4, 5, 6, 7)
  horizons: [5000, 20000]   # coverage after this many steps, from one long episode per start
  starts: 10                # fresh starts for coverage and collisions
  light_starts: 10          # starts for the light ring radius (mean distance, second half)
  dark_starts: 3            # starts in the dark, intact and without proximity synapses
  dark_steps: 2000
  transfer_starts: 10       # virtual-Khepera checks per best (the twin robot where offered)
  transfer_duration: 10.0   # s each (real time)
experiments: [obstacle, light]
cells:
  # a cell: set (overrides for every experiment), obstacle / light (for one), task (another
  # task file for an experiment), experiments (a subset)
  default: {}
  ir_measured: {set: {robot.ir_model: measured}}
  ir_ksim: {set: {robot.ir_model: ksim}}
  ir_roadnarrows: {set: {robot.ir_model: roadnarrows}}
  ir_measured_uniform:      # the measured curve, every robot alike (floors 64, gains 1)
    obstacle: {robot.ir.floor_sd_sensor: 0.0, robot.ir.floor_sd_day: 0.0,
               robot.ir.floor_sd_sensor_day: 0.0, robot.ir.gain_sd_sensor: 0.0,
               robot.ir.gain_sd_day: 0.0, robot.ir.gain_sd_sensor_day: 0.0}
    experiments: [obstacle]
  motor_noise_off: {set: {robot.noise.motor: 0.0}}
  latency_0: {set: {robot.latency_steps: 0}}
  latency_1: {set: {robot.latency_steps: 1}}
  bias_evolved: {obstacle: {variation.evolve_bias: true}, experiments: [obstacle]}
  bias_fixed: {light: {variation.evolve_bias: false}, experiments: [light]}
  cluttered: {task: {obstacle: obstacle_cluttered}, experiments: [obstacle]}
  nerd_rates: {set: {variation.chain: nerd}}
  nerd_selection: {set: {selection.method: nerd_poisson, selection.pressure: 1.0}}
  nerd_both: {set: {variation.chain: nerd, selection.method: nerd_poisson,
                    selection.pressure: 1.0}}
  old_world: {set: {robot.ir_model: roadnarrows, robot.noise.motor: 0.0,
                    robot.latency_steps: 0, variation.evolve_bias: true}}
