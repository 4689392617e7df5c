"""CMA-ES through the `cmaes` library (0.13.1) over the weights of a fixed recurrent network.

The topology (`cmaes.hidden` = k): the task's inputs, the 2 motor outputs and k hidden neurons;
every input and every non-input neuron feeds every non-input neuron, so outputs and hidden
neurons form one fully recurrent layer with self-loops, and an input reaches an output in one
step as in ENS3's networks. The search vector holds one weight per synapse (in the order of
`synapse_keys`) and, only with variation.evolve_bias, one bias per non-input neuron after them;
otherwise every bias is 0, as in the paper's experiments. Weights and biases are bounded by
variation.weight_bound / bias_bound (cmaes resamples, then clips). The population size is the
config's `population`; cmaes minimises, so it is told the negated fitness. No restarts.

The optimiser's state (every attribute of the CMA object: mean, covariance, paths, step size,
generation, and the numpy RandomState it samples from) goes into the JSON checkpoint,
encoded bit-exactly (base.encode). Not the library's __getstate__: it keeps only the upper
triangle of C, and C is not exactly symmetric between eigendecompositions, so a run resumed
from it drifts from the uninterrupted one within a few generations (measured).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from cmaes import CMA

from ..defaults import section
from ..ens3.algorithm import GenerationResult, Scored
from ..ens3.genome import Genome
from ..errors import UserError
from .base import (
    check_section,
    configured_episode_seeds,
    costs_of,
    decode,
    encode,
    episode_seed_of,
    make_result,
)

STATE_FORMAT = "ens3-mj-cmaes-state"
STATE_VERSION = 1
# The cmaes: section of tasks/_defaults.yaml (its one source): the keys and types a run accepts.
DEFAULTS: dict[str, Any] = section("cmaes")


#: Parameters CMA-ES may search: its covariance is n x n and is eigendecomposed (O(n^3)).
MAX_PARAMS = 2000


def synapse_keys(n_in: int, n_out: int, hidden: int) -> list[tuple[int, int]]:
    """(source, target) of every synapse of the fixed network, in vector order."""
    non_input = range(n_in, n_in + n_out + hidden)
    return [(s, t) for t in non_input for s in range(n_in + n_out + hidden)]


def to_genome(x: np.ndarray, inputs: list[str], outputs: list[str], hidden: int,
              evolve_bias: bool) -> Genome:
    """A search vector as a network in the project's format."""
    n_in, n_out = len(inputs), len(outputs)
    keys = synapse_keys(n_in, n_out, hidden)
    non_input = list(range(n_in, n_in + n_out + hidden))
    values = [float(v) for v in x]
    bias = ({n: values[len(keys) + k] for k, n in enumerate(non_input)} if evolve_bias
            else dict.fromkeys(non_input, 0.0))
    return Genome(inputs=list(inputs), outputs=list(outputs),
                  hidden=list(range(n_in + n_out, n_in + n_out + hidden)), bias=bias,
                  synapses=dict(zip(keys, values[:len(keys)], strict=True)),
                  next_id=n_in + n_out + hidden)


class CMAESAlgorithm:
    """cmaes.CMA behind ask / tell / state_dict."""

    def __init__(self, cfg: Mapping[str, Any], inputs: list[str], outputs: list[str],
                 episode_seeds: list[int] | None, build: bool = True) -> None:
        s = check_section(cfg.get("cmaes"), DEFAULTS, "cmaes")
        if s["hidden"] < 0 or s["sigma"] <= 0:
            raise UserError(f"cmaes.hidden={s['hidden']} must be >= 0 and cmaes.sigma="
                            f"{s['sigma']} > 0")
        n_non = len(outputs) + s["hidden"]  # every neuron feeds every non-input neuron
        n_par = (len(inputs) + n_non) * n_non + n_non
        if n_par > MAX_PARAMS:
            raise UserError(f"cmaes.hidden={s['hidden']} gives {n_par} parameters, more than "
                            f"{MAX_PARAMS} (CMA-ES keeps a {MAX_PARAMS} x {MAX_PARAMS} "
                            "covariance and decomposes it); use fewer hidden neurons")
        pop = cfg["population"]
        if isinstance(pop, bool) or not isinstance(pop, int) or pop < 2:
            raise UserError(f"population={pop!r} must be a whole number >= 2")
        var = cfg.get("variation") or {}
        self.hidden = int(s["hidden"])
        self.evolve_bias = bool(var.get("evolve_bias", False))
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.seed = int(cfg["seed"])
        self.costs = costs_of(cfg)
        self.episode_seeds = episode_seeds
        self.popsize = pop
        n_syn = len(synapse_keys(len(inputs), len(outputs), self.hidden))
        n_bias = (len(outputs) + self.hidden) if self.evolve_bias else 0
        wb, bb = float(var.get("weight_bound", 10.0)), float(var.get("bias_bound", 10.0))
        if abs(s["mean"]) >= min(wb, bb if n_bias else wb):
            raise UserError(f"cmaes.mean={s['mean']} must lie inside the weight bounds")
        self.bounds = np.array([[-wb, wb]] * n_syn + [[-bb, bb]] * n_bias)
        self.generation = 0
        self._pending: list[np.ndarray] | None = None
        self.cma: CMA | None = None
        if build:
            self.cma = CMA(mean=np.full(n_syn + n_bias, s["mean"]), sigma=s["sigma"],
                           bounds=self.bounds, seed=self.seed, population_size=pop,
                           lr_adapt=bool(s["lr_adapt"]))
            # cmaes leaves its stopping-rule history uninitialised (np.empty) until written;
            # NaN makes the checkpoint a function of the run alone (only should_stop reads it,
            # after every entry is written)
            self.cma._funhist_values[:] = np.nan

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], inputs: list[str],
                    outputs: list[str]) -> CMAESAlgorithm:
        return cls(cfg, inputs, outputs, configured_episode_seeds(cfg))

    @property
    def population_size(self) -> int:
        return self.popsize

    @property
    def dim(self) -> int:
        return len(self.bounds)

    def episode_seed(self, generation: int) -> int:
        return episode_seed_of(self.episode_seeds, self.seed, generation)

    def genome(self, x: np.ndarray) -> Genome:
        return to_genome(x, self.inputs, self.outputs, self.hidden, self.evolve_bias)

    def ask(self) -> tuple[int, list[Genome]]:
        if self._pending is None:
            self._pending = [self.cma.ask() for _ in range(self.popsize)]
        return self.episode_seed(self.generation), [self.genome(x) for x in self._pending]

    def tell(self, task_fitness: Sequence[float] | Sequence[Scored]) -> GenerationResult:
        if self._pending is None:
            raise RuntimeError("tell() called without a pending ask(); call ask() first")
        seed, genomes = self.ask()
        result = make_result(self.generation, seed, task_fitness, genomes, self.costs)
        self.cma.tell([(x, -f) for x, f in zip(self._pending, result.fitness, strict=True)])
        self._pending = None
        self.generation += 1
        return result

    def state_dict(self) -> dict[str, Any]:
        lib = {k: v for k, v in vars(self.cma).items() if k != "_rng"}
        return {"format": STATE_FORMAT, "version": STATE_VERSION,
                "generation": self.generation, "seed": self.seed,
                "inputs": self.inputs, "outputs": self.outputs,
                "episode_seeds": self.episode_seeds,
                "cma": encode(lib), "rng": encode(self.cma._rng.get_state()),
                "pending": None if self._pending is None else encode(list(self._pending))}

    @classmethod
    def from_state_dict(cls, cfg: Mapping[str, Any], d: Mapping[str, Any]) -> CMAESAlgorithm:
        if not isinstance(d, Mapping) or d.get("format") != STATE_FORMAT:
            raise UserError(f"checkpoint: not a CMA-ES state (format {STATE_FORMAT!r} "
                            "expected)")
        if d.get("version") != STATE_VERSION:
            raise UserError(f"checkpoint: CMA-ES state version {d.get('version')!r}, this "
                            f"ens3-mj reads {STATE_VERSION}")
        try:
            obj = cls(cfg, d["inputs"], d["outputs"], d["episode_seeds"], build=False)
            cma = CMA.__new__(CMA)
            vars(cma).update(decode(d["cma"]))
            cma._rng = np.random.RandomState()
            cma._rng.set_state(decode(d["rng"]))
            obj.cma = cma
            obj.generation = int(d["generation"])
            obj._pending = None if d["pending"] is None else list(decode(d["pending"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise UserError(f"checkpoint: malformed CMA-ES state ({type(exc).__name__}: {exc});"
                            " use a checkpoint written by ens3_mj.evolve algorithm=cmaes"
                            ) from None
        if cma.dim != obj.dim:
            raise UserError(f"checkpoint: CMA-ES state has {cma.dim} parameters, the config's "
                            f"network {obj.dim}; resume with the config the run was started "
                            "with")
        return obj
