# Defaults shared by every task; each tasks/NAME.yaml starts from these (not a task itself).
# Override any key on the command line: python -m ens3_mj.evolve task=light seed=3 population=30
seed: 0                 # master seed: start poses, sensor noise and variation all derive from it
population: 50          # target mean population size (the population size n(t) fluctuates)
generations: 50
steps: 5000             # control steps per evaluation (one paper "time step" = one control period)
workers: 0              # evaluation processes; 0 = one per core
evaluator: pool         # pool (local processes) | ray (a Ray cluster, pip install '.[distributed]')
ray_address: null       # Ray cluster address for evaluator=ray; null starts a local Ray instance
out: null               # run directory; default runs/<task>-seed<seed>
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
  noise:
    proximity: 0.10     # multiplicative, uniform +-10 %
    proximity_floor: 10 # additive noise floor, uniform 0..10
    light: 0.05         # multiplicative, uniform +-5 %
selection:
  pressure: 4.0         # rank-based: weight exp(-pressure * rank / (n - 1))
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
  evolve_bias: true
  weight_bound: 10.0     # weights clipped to [-10, 10]
  bias_bound: 10.0
  new_weight: 3.0        # a new synapse starts at U(-3, 3)
  max_hidden: 50
  require_change: true   # redraw a variation pass that left the child unchanged
schedule: []            # [{generation: 50, p_delete_neuron: 0.05}, ...] operator changes
