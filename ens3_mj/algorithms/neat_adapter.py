"""NEAT through neat-python 2.0.0, driven one generation at a time to fit ask / tell.

The library does the algorithm: `neat.Population` creates and speciates the first population,
`DefaultReproduction.reproduce` (stagnation, fitness sharing, elitism, crossover, mutation) and
`DefaultSpeciesSet.speciate` make every next one; tell() calls them in the order of
`Population.run`. Only the evaluation is ours: each NEAT genome is converted to the project's
Genome so that the fast evaluator (and the composer task) run it unchanged.

Network semantics. Our neurons are additive tanh units updated synchronously,
o_i(t+1) = tanh(theta_i + sum_j w_ij o_j(t)), inputs are buffers. neat-python's
`nn.RecurrentNetwork` is also one synchronous, double-buffered step per call (inputs reach an
output in one step) with o = act(bias + response * agg(w * o)). The config therefore fixes
aggregation = sum, response = 1 and registers `ens3_tanh` = math.tanh (neat's own "tanh" is
tanh(2.5 z)); biases stay 0 unless variation.evolve_bias. What cannot match exactly: neat sums a
node's inputs in connection order with Python floats, we use one BLAS dot product, so the two
networks agree to rounding (about 1e-15), not bit for bit; a node without enabled incoming
connections outputs 0 in neat, so its bias is written as 0 here (it would give tanh(bias) in our
model). The converted genome, not neat's network, is what gets evaluated, so fast evaluator and
composer task agree bit for bit.

Randomness. neat-python draws from Python's global `random`; every library call runs with our
own saved state swapped in (and the caller's restored after), so a run is reproducible and its
`random` state goes into the JSON checkpoint with the population, species, innovation tracker
and counters.
"""

from __future__ import annotations

import math
import os
import random
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from itertools import count
from typing import Any

import neat
from neat.reporting import ReporterSet
from neat.species import Species

from ..defaults import section
from ..ens3.algorithm import GenerationResult, Scored
from ..ens3.genome import Genome
from ..errors import UserError
from .base import (
    check_section,
    configured_episode_seeds,
    costs_of,
    episode_seed_of,
    make_result,
)

STATE_FORMAT = "ens3-mj-neat-state"
STATE_VERSION = 1
ACTIVATION = "ens3_tanh"

# The neat: section of tasks/_defaults.yaml (its one source): the keys and types a run accepts.
DEFAULTS: dict[str, Any] = section("neat")


def ens3_tanh(z: float) -> float:
    """Our transfer function, tanh without neat's 2.5 gain."""
    return math.tanh(z)


def _ini(s: dict[str, Any], pop: int, n_in: int, n_out: int, wb: float, bb: float,
         evolve_bias: bool) -> str:
    b = s if evolve_bias else {"bias_init_stdev": 0.0, "bias_mutate_rate": 0.0,
                               "bias_mutate_power": 0.0, "bias_replace_rate": 0.0}
    yes = lambda v: "True" if v else "False"  # noqa: E731
    return f"""[NEAT]
fitness_criterion = max
fitness_threshold = inf
no_fitness_termination = True
pop_size = {pop}
reset_on_extinction = {yes(s['reset_on_extinction'])}

[DefaultGenome]
num_inputs = {n_in}
num_outputs = {n_out}
num_hidden = 0
feed_forward = False
initial_connection = {s['initial_connection']}
compatibility_disjoint_coefficient = {s['compatibility_disjoint_coefficient']!r}
compatibility_weight_coefficient = {s['compatibility_weight_coefficient']!r}
conn_add_prob = {s['conn_add_prob']!r}
conn_delete_prob = {s['conn_delete_prob']!r}
node_add_prob = {s['node_add_prob']!r}
node_delete_prob = {s['node_delete_prob']!r}
single_structural_mutation = {yes(s['single_structural_mutation'])}
activation_default = {ACTIVATION}
activation_options = {ACTIVATION}
activation_mutate_rate = 0.0
aggregation_default = sum
aggregation_options = sum
aggregation_mutate_rate = 0.0
bias_init_mean = 0.0
bias_init_stdev = {b['bias_init_stdev']!r}
bias_max_value = {bb!r}
bias_min_value = {-bb!r}
bias_mutate_power = {b['bias_mutate_power']!r}
bias_mutate_rate = {b['bias_mutate_rate']!r}
bias_replace_rate = {b['bias_replace_rate']!r}
response_init_mean = 1.0
response_init_stdev = 0.0
response_max_value = 1.0
response_min_value = 1.0
response_mutate_power = 0.0
response_mutate_rate = 0.0
response_replace_rate = 0.0
weight_init_mean = 0.0
weight_init_stdev = {s['weight_init_stdev']!r}
weight_max_value = {wb!r}
weight_min_value = {-wb!r}
weight_mutate_power = {s['weight_mutate_power']!r}
weight_mutate_rate = {s['weight_mutate_rate']!r}
weight_replace_rate = {s['weight_replace_rate']!r}
enabled_default = True
enabled_mutate_rate = {s['enabled_mutate_rate']!r}

[DefaultSpeciesSet]
compatibility_threshold = {s['compatibility_threshold']!r}

[DefaultStagnation]
species_fitness_func = {s['species_fitness_func']}
max_stagnation = {s['max_stagnation']}
species_elitism = {s['species_elitism']}

[DefaultReproduction]
elitism = {s['elitism']}
survival_threshold = {s['survival_threshold']!r}
min_species_size = {s['min_species_size']}
"""


def _check_values(s: dict[str, Any]) -> None:
    """What neat-python would accept silently or reject with a traceback mid-run."""
    from neat.genome import DefaultGenomeConfig
    from neat.math_util import stat_functions

    for key, v in s.items():
        if key.endswith(("_prob", "_rate")) or key == "survival_threshold":
            if not 0 <= v <= 1:
                raise UserError(f"neat.{key}={v} must be a probability in [0, 1]")
        elif isinstance(v, int | float) and not isinstance(v, bool) and v < 0:
            raise UserError(f"neat.{key}={v} must be >= 0")
    if s["compatibility_threshold"] <= 0:
        raise UserError("neat.compatibility_threshold must be > 0 (e.g. 3.0)")
    kind = s["initial_connection"].split()[0] if s["initial_connection"].split() else ""
    if kind not in DefaultGenomeConfig.allowed_connectivity:
        raise UserError(f"neat.initial_connection={s['initial_connection']!r} unknown; use one "
                        f"of {', '.join(DefaultGenomeConfig.allowed_connectivity)} (partial "
                        "ones with a fraction: 'partial_direct 0.5')")
    if s["species_fitness_func"] not in stat_functions:
        raise UserError(f"neat.species_fitness_func={s['species_fitness_func']!r} unknown; use "
                        f"one of {', '.join(stat_functions)}")


def neat_config(cfg: Mapping[str, Any], n_in: int, n_out: int) -> neat.Config:
    """The neat-python Config built from our `neat:` section and the shared keys."""
    s = check_section(cfg.get("neat"), DEFAULTS, "neat")
    _check_values(s)
    var = cfg.get("variation") or {}
    pop = cfg["population"]
    if isinstance(pop, bool) or not isinstance(pop, int) or pop < 2:
        raise UserError(f"population={pop!r} must be a whole number >= 2")
    text = _ini(s, pop, n_in, n_out, float(var.get("weight_bound", 10.0)),
                float(var.get("bias_bound", 10.0)), bool(var.get("evolve_bias", False)))
    fd, path = tempfile.mkstemp(prefix="ens3-mj-neat-", suffix=".ini")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        config = neat.Config(neat.DefaultGenome, neat.DefaultReproduction,
                             neat.DefaultSpeciesSet, neat.DefaultStagnation, path)
    except (RuntimeError, NameError, ValueError, AssertionError) as exc:
        raise UserError(f"neat: the library rejects the section ({' '.join(str(exc).split())})"
                        "; check the neat: keys against tasks/_defaults.yaml") from None
    finally:
        os.unlink(path)
    config.genome_config.add_activation(ACTIVATION, ens3_tanh)
    return config


def to_genome(g: neat.DefaultGenome, inputs: list[str], outputs: list[str]) -> Genome:
    """A NEAT genome in the project's network format (enabled connections only; neat's input
    -k-1 is input k, output j is neuron n_in+j, hidden nodes follow in key order)."""
    n_in, n_out = len(inputs), len(outputs)
    hidden_keys = sorted(k for k in g.nodes if k >= n_out)
    ids = {-(k + 1): k for k in range(n_in)}
    ids.update({j: n_in + j for j in range(n_out)})
    ids.update({h: n_in + n_out + r for r, h in enumerate(hidden_keys)})
    synapses: dict[tuple[int, int], float] = {}
    fed: set[int] = set()
    for (i, o), cg in g.connections.items():
        if cg.enabled:
            synapses[(ids[i], ids[o])] = float(cg.weight) * float(g.nodes[o].response)
            fed.add(o)
    bias = {ids[k]: (float(n.bias) if k in fed else 0.0) for k, n in g.nodes.items()}
    hidden = [ids[h] for h in hidden_keys]
    return Genome(inputs=list(inputs), outputs=list(outputs), hidden=hidden, bias=bias,
                  synapses=synapses, next_id=n_in + n_out + len(hidden))


# -- JSON state of neat-python's objects -----------------------------------------------------

def _peek(counter: count) -> tuple[int, count]:
    """The next value of an itertools.count and an equal fresh counter (reading consumes)."""
    n = next(counter)
    return n, count(n)


def _genome_state(g: neat.DefaultGenome) -> dict[str, Any]:
    def attrs(gene: Any) -> dict[str, Any]:
        return {a.name: getattr(gene, a.name) for a in gene._gene_attributes}

    return {"key": g.key, "fitness": g.fitness,
            "nodes": [[k, attrs(n)] for k, n in g.nodes.items()],
            "connections": [[list(k), c.innovation, attrs(c)] for k, c in g.connections.items()]}


def _genome_from_state(d: Mapping[str, Any], config: neat.Config) -> neat.DefaultGenome:
    gc = config.genome_config
    g = config.genome_type(d["key"])
    g.fitness = d["fitness"]
    for key, values in d["nodes"]:
        node = gc.node_gene_type(key)
        for name, v in values.items():
            setattr(node, name, v)
        g.nodes[key] = node
    for key, innovation, values in d["connections"]:
        cg = gc.connection_gene_type(tuple(key), innovation=innovation)
        for name, v in values.items():
            setattr(cg, name, v)
        g.connections[tuple(key)] = cg
    return g


def _random_state_to_json(state: tuple) -> list:
    version, internal, gauss_next = state
    return [version, list(internal), gauss_next]


def _random_state_from_json(d: Sequence) -> tuple:
    version, internal, gauss_next = d
    return (version, tuple(internal), gauss_next)


class NEATAlgorithm:
    """neat-python's population, species and reproduction behind ask / tell / state_dict."""

    def __init__(self, cfg: Mapping[str, Any], inputs: list[str], outputs: list[str],
                 episode_seeds: list[int] | None, build: bool = True) -> None:
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.seed = int(cfg["seed"])
        self.costs = costs_of(cfg)
        self.episode_seeds = episode_seeds
        self.config = neat_config(cfg, len(inputs), len(outputs))
        self._random: tuple | None = None
        self.generation = 0
        self.pop: neat.Population | None = None
        if build:
            saved = random.getstate()
            try:
                self.pop = neat.Population(self.config, seed=self.seed)  # seeds `random`
                self._random = random.getstate()
            finally:
                random.setstate(saved)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], inputs: list[str],
                    outputs: list[str]) -> NEATAlgorithm:
        return cls(cfg, inputs, outputs, configured_episode_seeds(cfg))

    @contextmanager
    def _library_random(self) -> Iterator[None]:
        """Run neat-python on this run's `random` state, leaving the caller's untouched."""
        saved = random.getstate()
        random.setstate(self._random)
        try:
            yield
            self._random = random.getstate()
        finally:
            random.setstate(saved)

    def episode_seed(self, generation: int) -> int:
        return episode_seed_of(self.episode_seeds, self.seed, generation)

    @property
    def population_size(self) -> int:
        return len(self.pop.population)

    def ask(self) -> tuple[int, list[Genome]]:
        genomes = [to_genome(g, self.inputs, self.outputs) for g in self.pop.population.values()]
        return self.episode_seed(self.generation), genomes

    def tell(self, task_fitness: Sequence[float] | Sequence[Scored]) -> GenerationResult:
        seed, genomes = self.ask()
        result = make_result(self.generation, seed, task_fitness, genomes, self.costs)
        pop, config = self.pop, self.config
        for g, f in zip(pop.population.values(), result.fitness, strict=True):
            g.fitness = float(f)
        with self._library_random():  # the rest of Population.run's generation body
            try:
                pop.population = pop.reproduction.reproduce(config, pop.species,
                                                            config.pop_size, pop.generation)
            except RuntimeError as exc:  # e.g. more species x min_species_size than population
                raise UserError(f"neat: {' '.join(str(exc).split())}; raise population, lower "
                                "neat.min_species_size or raise neat.compatibility_threshold"
                                ) from None
            if not pop.species.species:
                if not config.reset_on_extinction:
                    raise UserError("neat: every species went extinct; set "
                                    "neat.reset_on_extinction=true or raise neat.species_elitism")
                pop.population = pop.reproduction.create_new(config.genome_type,
                                                             config.genome_config,
                                                             config.pop_size)
            pop.species.speciate(config, pop.population, pop.generation)
            pop.generation += 1
        self.generation += 1
        result.next_population_size = len(pop.population)
        return result

    # -- checkpointing -------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        pop = self.pop
        rep, sset, gc = pop.reproduction, pop.species, self.config.genome_config
        genome_next, rep.genome_indexer = _peek(rep.genome_indexer)
        species_next, sset.indexer = _peek(sset.indexer)
        node_next = None
        if gc.node_indexer is not None:
            node_next, gc.node_indexer = _peek(gc.node_indexer)
        tracker = rep.innovation_tracker
        return {
            "format": STATE_FORMAT, "version": STATE_VERSION,
            "generation": self.generation, "neat_generation": pop.generation,
            "seed": self.seed, "inputs": self.inputs, "outputs": self.outputs,
            "episode_seeds": self.episode_seeds,
            "random": _random_state_to_json(self._random),
            "population": [_genome_state(g) for g in pop.population.values()],
            "species": [{"key": s.key, "created": s.created, "last_improved": s.last_improved,
                         "representative": s.representative.key,
                         "members": list(s.members), "fitness": s.fitness,
                         "adjusted_fitness": s.adjusted_fitness,
                         "fitness_history": list(s.fitness_history)}
                        for s in sset.species.values()],
            "genome_to_species": [[k, v] for k, v in sset.genome_to_species.items()],
            "species_next": species_next, "genome_next": genome_next, "node_next": node_next,
            "ancestors": [[k, list(v)] for k, v in rep.ancestors.items()],
            "innovation_counter": tracker.global_counter,
            "innovations": [[list(k), v] for k, v in tracker.generation_innovations.items()],
        }

    @classmethod
    def from_state_dict(cls, cfg: Mapping[str, Any], d: Mapping[str, Any]) -> NEATAlgorithm:
        if not isinstance(d, Mapping) or d.get("format") != STATE_FORMAT:
            raise UserError(f"checkpoint: not a NEAT state (format {STATE_FORMAT!r} expected)")
        if d.get("version") != STATE_VERSION:
            raise UserError(f"checkpoint: NEAT state version {d.get('version')!r}, this ens3-mj "
                            f"reads {STATE_VERSION}")
        try:
            obj = cls(cfg, d["inputs"], d["outputs"], d["episode_seeds"], build=False)
            config = obj.config
            reporters = ReporterSet()
            sset = config.species_set_type(config.species_set_config, reporters)
            population = {}
            for gd in d["population"]:
                g = _genome_from_state(gd, config)
                population[g.key] = g
            for sd in d["species"]:
                s = Species(sd["key"], sd["created"])
                s.last_improved = sd["last_improved"]
                s.representative = population[sd["representative"]]
                s.members = {k: population[k] for k in sd["members"]}
                s.fitness, s.adjusted_fitness = sd["fitness"], sd["adjusted_fitness"]
                s.fitness_history = list(sd["fitness_history"])
                sset.species[s.key] = s
            sset.genome_to_species = {k: v for k, v in d["genome_to_species"]}
            sset.indexer = count(d["species_next"])
            # the library's own restore path (it draws no random numbers without a seed) ...
            pop = neat.Population(config, initial_state=(population, sset,
                                                         d["neat_generation"]))
            # ... plus the counters and the innovation tracker it does not restore itself
            rep = pop.reproduction
            rep.genome_indexer = count(d["genome_next"])
            rep.ancestors = {k: tuple(v) for k, v in d["ancestors"]}
            rep.innovation_tracker.global_counter = d["innovation_counter"]
            rep.innovation_tracker.generation_innovations = {
                tuple(k): v for k, v in d["innovations"]}
            config.genome_config.innovation_tracker = rep.innovation_tracker
            gc = config.genome_config
            gc.node_indexer = None if d["node_next"] is None else count(d["node_next"])
            obj.pop = pop
            obj.generation = int(d["generation"])
            obj._random = _random_state_from_json(d["random"])
            obj.seed = int(d["seed"])
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"checkpoint: malformed NEAT state ({type(exc).__name__}: {exc}); "
                            "use a checkpoint written by ens3_mj.evolve algorithm=neat") from None
        return obj
