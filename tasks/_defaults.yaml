# Defaults shared by every task; each tasks/NAME.yaml starts from these (not a task itself).
# Override any key on the command line: python -m ens3_mj.evolve task=light seed=3 population=30
seed: 0                 # master seed: start poses, sensor noise and variation all derive from it
population: 50          # target mean population size (the population size n(t) fluctuates)
generations: 50         # generations to run (each evaluates the whole population once)
steps: 5000             # control steps per evaluation (one paper "time step" = one control period)
workers: 0              # evaluation processes; 0 = one per core
evaluator: pool         # pool (local processes) | ray (a Ray cluster, pip install '.[distributed]')
ray_address: null       # Ray cluster address for evaluator=ray; null starts a local Ray instance
out: null               # run directory; default runs/<task>-seed<seed>, or -2, -3, ... if it exists
algorithm: ens3         # ens3 | neat | cmaes (docs/algorithm.md, "Comparing algorithms"). ENS3's
                        # settings are population, selection, costs, variation and schedule below;
                        # neat and cmaes read population (their exact population size), costs,
                        # variation.weight_bound / bias_bound / evolve_bias and their own section
episodes_from: null     # neat/cmaes only: a run folder whose history.csv gives each generation's
                        # episode seed (the same start poses and noise as that run; compare passes
                        # the ENS3 run of the same seed); null = drawn from seed and generation
episodes: 1             # episodes per evaluation: each individual is scored on K episodes (start
                        # poses, robot draws, noise), the same K for the whole generation; 1 = the
                        # paper (one episode, shared by the generation)
episodes_aggregate: mean  # how the K episodes make one fitness: mean | min | median
validation:             # the run's winner (best.json), re-scored on episodes selection never saw
  episodes: 10          # fixed validation episodes per candidate; 0 = off (best.json = the highest
                        # training score, the paper's pick); on, best_train.json keeps that one
  top: 1                # candidates per generation: its best `top` by training fitness
log:
  rrd: true             # write RUN_DIR/recording.rrd (log=none turns logging off)
  spawn: false          # stream to a Rerun viewer started on this machine
  connect: null         # stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy
  replay_every: 5       # replay the best of every N-th generation (and the last) into the recording
  replay_stride: 5      # record every 5th control step of a replay (5 Hz); 1 = every step
robot:
  control_period: 0.04  # s; > the 30 ms serial round trip of N, O and D at 38400 baud
  physics_timestep: 0.02  # s; 2 physics steps per control step, stable with implicitfast
  max_speed: 10         # wheel speed (pulses / 10 ms, 8.3 mm/s each) at motor signal 1.0
  quantize_speed: true  # send integer speeds, as the real robot takes
  ir_model: measured    # IR proximity: measured (fitted to a real Khepera II) | roadnarrows | ksim
  ir:                   # ir_model=measured, estimated from data/khepera2_ir_measured.json
    floor_median: 64    # counts: each sensor's constant floor, median over robots
    floor_sd_sensor: 0.43 # sd of log(floor) from sensor to sensor
    floor_sd_day: 0.16  # sd of log(floor) shared by all 8 sensors (day to day)
    floor_sd_sensor_day: 0.19  # sd of log(floor) of one sensor on one day (sensor x day)
    gain_sd_sensor: 0.16  # sd of log(gain) from sensor to sensor
    gain_sd_day: 0.17   # sd of log(gain) shared by all sensors (day to day)
    gain_sd_sensor_day: 0.10   # sd of log(gain) of one sensor on one day (sensor x day)
    noise_sd: 5         # per-reading noise, counts (sd)
    noise_rel: 0.02     # per-reading noise, relative (sd)
  noise:
    proximity: 0.10     # roadnarrows and ksim: multiplicative, uniform +-10 %
    proximity_floor: 10 # roadnarrows: additive noise floor, uniform 0..10
    light: 0.05         # multiplicative, uniform +-5 %
    motor: 0.10         # motion noise: each wheel's speed x U(0.9, 1.1), the rotation x
                        # U(0.95, 1.05), every control step (the paper's simulator); 0 = off
  latency_steps: 1      # the network acts on readings this many control periods old, as over
                        # the serial line (measured on the virtual Khepera, docs/transfer.md)
selection:
  pressure: 4.0         # rank-based: weight exp(-pressure * rank / (n - 1))
  method: rank          # rank | nerd_poisson (NERD's soft-max Poisson ranking; its pressure is 1.0)
costs:
  neuron: 0.0           # fitness cost per hidden neuron per evaluation
  synapse: 0.0          # fitness cost per synapse per evaluation
variation:               # ENS3 variation operator V (docs/algorithm.md justifies each default)
  p_insert_neuron: 0.02  # per non-input neuron: grow a new hidden neuron feeding it
  p_delete_neuron: 0.01  # per hidden neuron (its synapses go with it)
  p_insert_synapse: 0.05 # per non-input neuron: one new incoming synapse
  p_delete_synapse: 0.02 # per synapse
  p_change_weight: 0.3   # per synapse
  sigma_weight: 0.5      # Gaussian weight step
  p_change_bias: 0.3     # per non-input neuron (only when evolve_bias)
  sigma_bias: 0.5        # Gaussian bias step
  evolve_bias: false     # the paper: biases fixed at zero (true: evolve them)
  weight_bound: 10.0     # weights clipped to [-10, 10]
  bias_bound: 10.0       # biases clipped to [-10, 10]
  new_weight: 3.0        # a new synapse starts at U(-3, 3)
  max_hidden: 50         # no insertion beyond this many hidden neurons
  require_change: true   # redraw a variation pass that left the child unchanged
  chain: ens3mj          # ens3mj (the rates above) | nerd (NERD's operator chain and rates)
schedule: []            # [{generation: 50, p_delete_neuron: 0.05}, ...] operator changes
neat:                    # algorithm=neat: neat-python 2.0.0 (names as in its config file)
  initial_connection: full_direct  # NEAT's minimal start: every input to every output
  compatibility_threshold: 3.0  # genomic distance below which two genomes share a species
  compatibility_disjoint_coefficient: 1.0  # distance weight of disjoint and excess genes
  compatibility_weight_coefficient: 0.5  # distance weight of matching genes' weight difference
  conn_add_prob: 0.5       # per child: add a connection
  conn_delete_prob: 0.2    # per child: delete a connection
  node_add_prob: 0.2       # per child: add a node (splitting a connection)
  node_delete_prob: 0.1    # per child: delete a node
  single_structural_mutation: false  # true: at most one structural change per child
  weight_init_stdev: 1.0   # new weights N(0, 1), clipped to +-variation.weight_bound
  weight_mutate_rate: 0.8  # per weight: perturb by N(0, weight_mutate_power)
  weight_mutate_power: 0.5 # = variation.sigma_weight
  weight_replace_rate: 0.1 # per weight: replace by a new N(0, weight_init_stdev) draw
  enabled_mutate_rate: 0.01  # per connection: flip its enabled flag
  bias_init_stdev: 1.0     # bias settings apply only with variation.evolve_bias: true
  bias_mutate_rate: 0.7    # per bias: perturb by N(0, bias_mutate_power)
  bias_mutate_power: 0.5   # sd of a bias perturbation
  bias_replace_rate: 0.1   # per bias: replace by a new N(0, bias_init_stdev) draw
  elitism: 2               # per species, carried over unchanged
  survival_threshold: 0.2  # share of each species that may reproduce
  min_species_size: 2      # fewest offspring a species is given
  max_stagnation: 20       # generations without improvement before a species is removed
  species_elitism: 2       # best species kept whatever their stagnation
  species_fitness_func: max  # a species' fitness from its members': max | mean | median
  reset_on_extinction: true  # all species extinct: start a new random population
cmaes:                   # algorithm=cmaes: cmaes 0.13.1 over a fixed network
  hidden: 4                # k hidden neurons; every input and every non-input neuron feeds every
                           # non-input neuron (outputs and hidden: fully recurrent, self-loops)
  sigma: 1.0               # initial step size
  mean: 0.0                # initial mean of every weight (and bias)
  lr_adapt: false          # cmaes' learning-rate adaptation (Nomura et al. 2023)
