seed: 2
population: 40
generations: 80
steps: 2000
workers: 1
evaluator: pool
ray_address: null
out: runs/search/combo_all/obstacle-seed2
algorithm: ens3
episodes_from: null
episodes: 3
episodes_aggregate: mean
validation:
  episodes: 10
  top: 1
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
  p_insert_synapse: 0.15
  p_delete_synapse: 0.02
  p_change_weight: 0.3
  sigma_weight: 0.5
  p_change_bias: 0.3
  sigma_bias: 0.5
  evolve_bias: false
  weight_bound: 10.0
  bias_bound: 10.0
  new_weight: 10.0
  max_hidden: 50
  require_change: true
  chain: ens3mj
schedule:
- generation: 50
  p_delete_neuron: 0.05
  p_delete_synapse: 0.08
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
task: obstacle
experiment: obstacle
inputs:
- proximity
- constant
terminate_on_collision: true
fitness:
  variant: fm
  beta: 1.0
  window: 10
arena:
  size: 1.0
  wall_height: 0.05
  wall_thickness: 0.02
  obstacles:
  - shape: box
    pos:
    - 0.22
    - 0.2
    size:
    - 0.1
    - 0.04
    yaw: 30
  - shape: box
    pos:
    - -0.25
    - -0.22
    size:
    - 0.05
    - 0.12
    yaw: 0
  - shape: cylinder
    pos:
    - -0.22
    - 0.25
    radius: 0.06
  - shape: cylinder
    pos:
    - 0.28
    - -0.25
    radius: 0.045
  - shape: box
    pos:
    - 0.0
    - 0.0
    size:
    - 0.06
    - 0.06
    yaw: 45
  lamps: []
provenance:
  run_id: obstacle-seed2-20261225T084344Z-239f90
  ens3_mj: 0.1.0
  git_commit: 614ff5b67be112ec35f90f9269960da4e173a8ae
  command: .venv/bin/python -m ens3_mj.evolve task=obstacle seed=2 generations=80
    population=40 steps=2000 episodes=3 fitness.variant=fm 'inputs=[proximity,constant]'
    variation.new_weight=10.0 variation.p_insert_synapse=0.15 out=runs/search/combo_all/obstacle-seed2
    log=none workers=1 evaluator=pool
  cwd: .
  date: '2026-12-25T08:43:44+00:00'
  host: vm
  platform: Linux-7.3.0-fc-v793-x86_64-with-glibc2.36
  python: 3.11.7
  mujoco: 4.0.1
  dm_control: 1.0.52
  numpy: 2.4.6
  rerun_sdk: 0.41.0
