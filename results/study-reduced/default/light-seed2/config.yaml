seed: 2
population: 40
generations: 50
steps: 2000
workers: 1
evaluator: pool
ray_address: null
out: runs/study/default/light-seed2
algorithm: ens3
episodes_from: null
log:
  rrd: false
  spawn: false
  connect: null
  replay_every: 5
  replay_stride: 5
robot:
  control_period: 0.04
  physics_timestep: 0.02
  max_speed: 10
  quantize_speed: true
  ir_model: measured
  ir:
    floor_median: 64
    floor_sd_sensor: 0.43
    floor_sd_day: 0.16
    floor_sd_sensor_day: 0.19
    gain_sd_sensor: 0.16
    gain_sd_day: 0.17
    gain_sd_sensor_day: 0.1
    noise_sd: 5
    noise_rel: 0.02
  noise:
    proximity: 0.1
    proximity_floor: 10
    light: 0.05
    motor: 0.1
  latency_steps: 1
selection:
  pressure: 4.0
  method: rank
costs:
  neuron: 0.0
  synapse: 0.0
variation:
  p_insert_neuron: 0.02
  p_delete_neuron: 0.01
  p_insert_synapse: 0.05
  p_delete_synapse: 0.02
  p_change_weight: 0.3
  sigma_weight: 0.5
  p_change_bias: 0.3
  sigma_bias: 0.5
  evolve_bias: false
  weight_bound: 10.0
  bias_bound: 10.0
  new_weight: 3.0
  max_hidden: 50
  require_change: true
  chain: ens3mj
schedule: []
neat:
  initial_connection: full_direct
  compatibility_threshold: 3.0
  compatibility_disjoint_coefficient: 1.0
  compatibility_weight_coefficient: 0.5
  conn_add_prob: 0.5
  conn_delete_prob: 0.2
  node_add_prob: 0.2
  node_delete_prob: 0.1
  single_structural_mutation: false
  weight_init_stdev: 1.0
  weight_mutate_rate: 0.8
  weight_mutate_power: 0.5
  weight_replace_rate: 0.1
  enabled_mutate_rate: 0.01
  bias_init_stdev: 1.0
  bias_mutate_rate: 0.7
  bias_mutate_power: 0.5
  bias_replace_rate: 0.1
  elitism: 2
  survival_threshold: 0.2
  min_species_size: 2
  max_stagnation: 20
  species_elitism: 2
  species_fitness_func: max
  reset_on_extinction: true
cmaes:
  hidden: 4
  sigma: 1.0
  mean: 0.0
  lr_adapt: false
task: light
experiment: light
inputs:
- proximity
- light
terminate_on_collision: false
fitness:
  alpha: 0.1
  beta: 0.1
  gamma: 1.0
  forward_only: false
arena:
  size: 1.0
  wall_height: 0.05
  wall_thickness: 0.02
  obstacles: []
  lamps:
  - pos:
    - 0.0
    - 0.0
    height: 0.04
  min_lamp_distance: 0.25
provenance:
  run_id: light-seed2-20261215T173036Z-927ff3
  ens3_mj: 0.1.0
  git_commit: 4a6e76a5aa99092c4833c62f66194f84ff38252c
  command: .venv/bin/python -m ens3_mj.evolve task=light seed=2 generations=50
    population=40 steps=2000 out=runs/study/default/light-seed2 log=none workers=1
    evaluator=pool
  cwd: .
  date: '2026-12-15T17:30:36+00:00'
  host: vm
  platform: Linux-6.18.44-fc-v2633-x86_64-with-glibc2.36
  python: 3.11.7
  mujoco: 4.0.1
  dm_control: 1.0.52
  numpy: 2.4.6
  rerun_sdk: 0.41.0
