# The search study of issue 23 (python -m ens3_mj.study grid=tasks/_study_search.yaml): which
# evaluation protocol and which search factor, alone or combined, let evolution find an explorer
# in the default (measured) world. Every run validates its winner (validation.episodes: 10, the
# default), and every cell is measured on that winner from 10 fresh starts, beside the training
# pick (best_train.json, the paper's) and the hand-built explorer and wall follower in the
# same world. Obstacle only; the light task gets its own grid once the protocol is chosen.
seeds: 3
scale: reduced
scales:
  tiny:                     # a pipeline check (tests): its numbers say nothing
    obstacle: {generations: 3, population: 6, steps: 100}
    measure: {horizons: [100, 300], starts: 2, transfer_starts: 1, transfer_duration: 1.0}
  reduced:                  # as tasks/_study.yaml's reduced scale (3200 evaluations per run)
    obstacle: {generations: 80, population: 40, steps: 2000}
  paper:
    obstacle: {generations: 200, population: 50, steps: 5000}
measure:
  horizons: [5000, 20000]   # coverage after this many steps, from one long episode per start
  starts: 10                # fresh starts (seeds 1000-1009: none is a training or validation seed)
  light_starts: 10
  dark_starts: 3
  dark_steps: 2000
  transfer_starts: 5        # virtual-Khepera checks per winner (the measured twin)
  transfer_duration: 10.0
experiments: [obstacle]
cells:
  default: {}                                        # the paper's protocol, winner validated
  k3_mean: {set: {episodes: 3}}                      # several episodes per evaluation
  k3_min: {set: {episodes: 3, episodes_aggregate: min}}
  k5_mean: {set: {episodes: 5}}
  fm: {set: {fitness.variant: fm}}                   # Floreano-Mondada, windowed turning term
  straight: {set: {fitness.variant: straight}}       # F1 + beta (1 - dM), windowed
  bias: {set: {variation.evolve_bias: true}}         # a steerable drive through the biases
  constant: {set: {inputs: [proximity, constant]}}   # ... or through a constant input
  new_weight_10: {set: {variation.new_weight: 10.0, variation.sigma_weight: 1.0}}
  insert_high: {set: {variation.p_insert_synapse: 0.15, variation.p_insert_neuron: 0.05}}
  pop_80: {set: {population: 80, generations: 40}}  # population x generations, equal budget
  combo_fm_bias: {set: {episodes: 3, fitness.variant: fm, variation.evolve_bias: true}}
  combo_fm_constant: {set: {episodes: 3, fitness.variant: fm, inputs: [proximity, constant]}}
  combo_straight_constant: {set: {episodes: 3, fitness.variant: straight,
                                  inputs: [proximity, constant]}}
  combo_all: {set: {episodes: 3, fitness.variant: fm, inputs: [proximity, constant],
                    variation.new_weight: 10.0, variation.p_insert_synapse: 0.15}}
