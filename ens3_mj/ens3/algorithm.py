"""ENS3 as a small ask / evaluate / tell loop: p(t+1) = S . E . V . p(t).

``ask()`` applies V (mutation) and hands out the genomes with this generation's episode seed;
the caller runs E (the simulator) and passes the task fitness to ``tell()``, which subtracts
the size costs and applies S (selection). Everything random comes from one PCG64 generator,
and ``state_dict()`` / ``from_state_dict()`` checkpoint it, so a resumed run has exactly the
future of an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ens3_mj.defaults import default
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.selection import select, select_nerd
from ens3_mj.ens3.variation import VariationParams, check_field, mutate
from ens3_mj.errors import UserError

STATE_FORMAT = "ens3-mj-state"
STATE_VERSION = 1
#: Episode seeds are drawn from [0, SEED_LIMIT).
SEED_LIMIT = 2**31 - 1

_CONFIG_KEYS = ("population", "pressure", "variation", "schedule", "neuron_cost", "synapse_cost",
                "selection")
#: Selection rules: ours (rank-based, selection.select) and NERD's soft-max Poisson ranking.
SELECTIONS = ("rank", "nerd_poisson")


def _number(value: Any, key: str, minimum: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise UserError(f"{key} must be a finite number, got {value!r}")
    if value < minimum:
        raise UserError(f"{key} must be >= {minimum:g}, got {value!r}")
    return float(value)


@dataclass
class ENS3Config:
    """Algorithm settings. ``population`` is the target *mean* size D (n(t) fluctuates)."""

    # defaults: tasks/_defaults.yaml (the one source), as the task configs get them
    population: int = field(default_factory=lambda: default("population"))
    pressure: float = field(default_factory=lambda: float(default("selection.pressure")))
    variation: VariationParams = field(default_factory=VariationParams)
    schedule: dict[int, dict[str, Any]] = field(default_factory=dict)
    neuron_cost: float = field(default_factory=lambda: float(default("costs.neuron")))
    synapse_cost: float = field(default_factory=lambda: float(default("costs.synapse")))
    #: rank, or nerd_poisson (selection.select_nerd), for comparison
    selection: str = field(default_factory=lambda: default("selection.method"))

    def __post_init__(self) -> None:
        if self.selection not in SELECTIONS:
            raise UserError(f"selection method {self.selection!r} unknown; use one of "
                            f"{', '.join(SELECTIONS)}")
        p = self.population
        if isinstance(p, bool) or not isinstance(p, int) or p < 2:
            raise UserError(
                f"population must be a whole number >= 2 (the target mean population size), "
                f"got {p!r}; set e.g. population: 50"
            )
        self.pressure = _number(self.pressure, "pressure")
        self.neuron_cost = _number(self.neuron_cost, "neuron_cost")
        self.synapse_cost = _number(self.synapse_cost, "synapse_cost")
        if isinstance(self.variation, Mapping):
            self.variation = VariationParams.from_mapping(self.variation)
        if not isinstance(self.variation, VariationParams):
            raise UserError(f"variation must be a mapping of parameters, got {self.variation!r}")
        self.schedule = parse_schedule(self.schedule)

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None, where: str = "ens3") -> ENS3Config:
        """Build from a config mapping (e.g. YAML); unknown keys and bad values -> UserError."""
        if mapping is None:
            return cls()
        if not isinstance(mapping, Mapping):
            raise UserError(f"{where} must be a mapping, got {mapping!r}")
        unknown = [str(k) for k in mapping if k not in _CONFIG_KEYS]
        if unknown:
            raise UserError(
                f"{where}: unknown key {unknown[0]!r}; valid keys are {', '.join(_CONFIG_KEYS)}"
            )
        values = dict(mapping)
        if "variation" in values:
            values["variation"] = VariationParams.from_mapping(values["variation"], "variation")
        return cls(**values)

    def variation_at(self, generation: int) -> VariationParams:
        """Variation parameters in force at ``generation`` (schedule keys <= generation apply,
        later keys win)."""
        merged: dict[str, Any] = {}
        for start in sorted(self.schedule):
            if generation >= start:
                merged.update(self.schedule[start])
        return self.variation.with_overrides(merged) if merged else self.variation

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (schedule keys as strings); from_mapping reads it back."""
        return {
            "population": self.population,
            "pressure": self.pressure,
            "variation": self.variation.to_dict(),
            "schedule": {str(k): dict(v) for k, v in sorted(self.schedule.items())},
            "neuron_cost": self.neuron_cost,
            "synapse_cost": self.synapse_cost,
            "selection": self.selection,
        }


#: The one schedule form every message suggests: the list form the task files use (a mapping
#: {50: {p_delete_neuron: 0.05}} is read too).
SCHEDULE_EXAMPLE = "[{generation: 50, p_delete_neuron: 0.05}]"


def parse_schedule(schedule: Any) -> dict[int, dict[str, Any]]:
    if schedule is None:
        return {}
    if isinstance(schedule, list | tuple):
        schedule = _schedule_from_list(schedule)
    if not isinstance(schedule, Mapping):
        raise UserError(
            f"schedule must list start generations with parameter overrides, got {schedule!r}; "
            f"e.g. schedule={SCHEDULE_EXAMPLE}"
        )
    out: dict[int, dict[str, Any]] = {}
    for key, overrides in schedule.items():
        start: int | None = None
        if isinstance(key, int) and not isinstance(key, bool):
            start = key
        elif isinstance(key, str) and key.strip().isdigit():
            start = int(key)
        if start is None or start < 0:
            raise UserError(
                f"schedule key {key!r} must be a generation number >= 0; e.g. "
                f"schedule={SCHEDULE_EXAMPLE}"
            )
        if not isinstance(overrides, Mapping):
            raise UserError(
                f"schedule.{start} must be a mapping of variation parameters, got {overrides!r}"
            )
        out[start] = {
            str(k): check_field(str(k), v, f"schedule.{start}") for k, v in overrides.items()
        }
    return dict(sorted(out.items()))


def _schedule_from_list(entries: list[Any] | tuple[Any, ...]) -> dict[Any, dict[str, Any]]:
    """Accept the list form ``[{generation: 50, p_delete_neuron: 0.05}, ...]`` too."""
    out: dict[Any, dict[str, Any]] = {}
    for k, entry in enumerate(entries):
        if not isinstance(entry, Mapping) or "generation" not in entry:
            raise UserError(
                f"schedule[{k}] must be a mapping with a 'generation' key, got {entry!r}; "
                f"e.g. schedule={SCHEDULE_EXAMPLE}"
            )
        start = entry["generation"]
        if isinstance(start, bool) or not isinstance(start, int | str):
            raise UserError(f"schedule[{k}].generation must be a generation number, got {start!r}")
        key = int(start) if isinstance(start, str) and start.strip().isdigit() else start
        overrides = {n: v for n, v in entry.items() if n != "generation"}
        out.setdefault(key, {}).update(overrides)  # a repeated generation: later entries win
    return out


@dataclass
class GenerationResult:
    """What one tell() did: fitnesses, sizes, the best individual and the next population."""

    generation: int
    episode_seed: int
    task_fitness: list[float]  # as returned by the evaluator
    fitness: list[float]  # task fitness minus neuron and synapse costs (used for selection)
    protected: list[bool]  # which individuals were unmutated elite copies
    n_hidden: list[int]
    n_synapses: list[int]
    best_index: int
    best_genome: Genome
    population_size: int
    next_population_size: int
    offspring: list[int]  # entries each individual contributes to the next population
    variation: dict[str, Any]  # the variation parameters in force this generation
    # how each episode went, when tell() got evaluator results (EvalResult) rather than numbers
    steps: list[int] = field(default_factory=list)
    collided: list[bool] = field(default_factory=list)

    @property
    def collisions(self) -> int:
        """Individuals whose episode ended in a collision (0 when tell() got numbers)."""
        return sum(self.collided)

    @property
    def best_fitness(self) -> float:
        return self.fitness[self.best_index]

    @property
    def best_task_fitness(self) -> float:
        return self.task_fitness[self.best_index]

    @property
    def mean_fitness(self) -> float:
        return float(np.mean(self.fitness))

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (for logs); the best genome as its file dict."""
        d = dataclasses.asdict(self)
        d["best_genome"] = self.best_genome.to_dict()
        return d


class Scored(Protocol):
    """One genome's evaluation as an evaluator returns it (ens3_mj.evaluation.EvalResult):
    the task fitness and how the episode went."""

    fitness: float
    steps: int
    collided: bool


Evaluator = Callable[[int, list[Genome]], Sequence["float | Scored"]]


def task_fitness_of(results: Sequence[float | Scored]) -> tuple[np.ndarray, list[int], list[bool]]:
    """The task fitnesses of `results` (evaluator results or plain numbers) and, for evaluator
    results, their steps and collisions (empty lists for numbers)."""
    if len(results) > 0 and all(hasattr(r, "fitness") for r in results):
        return (np.asarray([r.fitness for r in results], dtype=np.float64),  # type: ignore
                [int(r.steps) for r in results], [bool(r.collided) for r in results])
    return np.asarray(results, dtype=np.float64), [], []


def ens3_config(cfg: Mapping[str, Any]) -> ENS3Config:
    """ENS3's settings from a resolved task config: its own sections (population, selection,
    variation, schedule, costs), each checked on the way in."""
    return ENS3Config.from_mapping({
        "population": cfg["population"],
        "pressure": cfg["selection"]["pressure"],
        "selection": cfg["selection"].get("method", "rank"),
        "variation": cfg["variation"],
        "schedule": cfg.get("schedule"),  # list or mapping form, parsed and checked there
        "neuron_cost": cfg["costs"]["neuron"],
        "synapse_cost": cfg["costs"]["synapse"],
    })


class ENS3:
    """The ENS3 loop state: population, generation counter, one random generator."""

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], inputs: Sequence[str],
                    outputs: Sequence[str]) -> ENS3:
        """A fresh run from a resolved task config (the algorithm registry's entry point)."""
        return cls(ens3_config(cfg), inputs, outputs, seed=cfg["seed"])

    def __init__(
        self,
        config: ENS3Config | Mapping[str, Any],
        inputs: Sequence[str],
        outputs: Sequence[str],
        seed: int,
    ) -> None:
        if not isinstance(config, ENS3Config):
            config = ENS3Config.from_mapping(config)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise UserError(f"seed must be a whole number >= 0, got {seed!r}")
        self.config = config
        self.seed = int(seed)
        self.inputs = list(inputs)
        self.outputs = list(outputs)
        self.rng = np.random.Generator(np.random.PCG64(self.seed))
        base = Genome.initial(self.inputs, self.outputs)
        # Generation 0: D copies of the start network; the first is the (unmutated) elite slot.
        self._population: list[tuple[Genome, bool]] = [
            (base, k == 0) for k in range(config.population)
        ]
        self.generation = 0
        self._pending: dict[str, Any] | None = None

    @property
    def population(self) -> list[tuple[Genome, bool]]:
        """Parents of the coming ask(): (genome, protected) pairs."""
        return list(self._population)

    @property
    def population_size(self) -> int:
        return len(self._population)

    def ask(self) -> tuple[int, list[Genome]]:
        """Mutate the non-protected members and return (episode_seed, genomes to evaluate).

        The episode seed is shared by the whole generation (common start pose and sensor
        noise). Calling ask() again before tell() returns the same pending generation.
        Treat the genomes as read-only.
        """
        if self._pending is None:
            params = self.config.variation_at(self.generation)
            episode_seed = int(self.rng.integers(0, SEED_LIMIT))
            genomes = [
                g.copy() if prot else mutate(g, params, self.rng) for g, prot in self._population
            ]
            self._pending = {
                "episode_seed": episode_seed,
                "genomes": genomes,
                "protected": [prot for _, prot in self._population],
            }
        return self._pending["episode_seed"], list(self._pending["genomes"])

    def tell(self, task_fitness: Sequence[float] | Sequence[Scored]) -> GenerationResult:
        """Apply costs, select the next population and advance the generation. Takes the
        evaluator's results (EvalResult: task fitness, steps, collision) or plain numbers."""
        if self._pending is None:
            raise RuntimeError("tell() called without a pending ask(); call ask() first")
        genomes: list[Genome] = self._pending["genomes"]
        task, steps, collided = task_fitness_of(task_fitness)
        if task.shape != (len(genomes),):
            raise ValueError(
                f"tell() needs one fitness per genome ({len(genomes)}), got shape {task.shape}"
            )
        if np.isnan(task).any():
            k = int(np.flatnonzero(np.isnan(task))[0])
            raise ValueError(f"fitness of individual {k} is NaN; the evaluator must return numbers")
        n_hidden = [g.n_hidden for g in genomes]
        n_syn = [g.n_synapses for g in genomes]
        cfg = self.config
        fitness = (
            task - cfg.neuron_cost * np.asarray(n_hidden) - cfg.synapse_cost * np.asarray(n_syn)
        )
        rule = select_nerd if cfg.selection == "nerd_poisson" else select
        chosen = rule(fitness, cfg.population, self.rng, cfg.pressure)
        best = chosen[0][0]  # the protected copy: highest fitness, ties to the lower index
        offspring = [0] * len(genomes)
        for i, _ in chosen:
            offspring[i] += 1
        result = GenerationResult(
            generation=self.generation,
            episode_seed=self._pending["episode_seed"],
            task_fitness=task.tolist(),
            fitness=fitness.tolist(),
            protected=list(self._pending["protected"]),
            n_hidden=n_hidden,
            n_synapses=n_syn,
            best_index=best,
            best_genome=genomes[best].copy(),
            population_size=len(genomes),
            next_population_size=len(chosen),
            offspring=offspring,
            variation=cfg.variation_at(self.generation).to_dict(),
            steps=steps,
            collided=collided,
        )
        self._population = [(genomes[i], prot) for i, prot in chosen]
        self._pending = None
        self.generation += 1
        return result

    def run(
        self,
        evaluate: Evaluator,
        generations: int,
        callback: Callable[[GenerationResult], None] | None = None,
    ) -> list[GenerationResult]:
        """Convenience loop: ``generations`` times ask, evaluate(seed, genomes), tell."""
        results = []
        for _ in range(generations):
            seed, genomes = self.ask()
            result = self.tell(evaluate(seed, genomes))
            results.append(result)
            if callback is not None:
                callback(result)
        return results

    # ------------------------------------------------------------------- checkpointing

    def state_dict(self) -> dict[str, Any]:
        """JSON-serialisable snapshot; a pending (asked, not told) generation is included."""
        pending = None
        if self._pending is not None:
            pending = {
                "episode_seed": self._pending["episode_seed"],
                "genomes": [g.to_dict() for g in self._pending["genomes"]],
                "protected": list(self._pending["protected"]),
            }
        return {
            "format": STATE_FORMAT,
            "version": STATE_VERSION,
            "generation": self.generation,
            "seed": self.seed,
            "inputs": list(self.inputs),
            "outputs": list(self.outputs),
            "config": self.config.to_dict(),
            "rng": self.rng.bit_generator.state,
            "population": [
                {"protected": prot, "genome": g.to_dict()} for g, prot in self._population
            ],
            "pending": pending,
        }

    @classmethod
    def from_state_dict(cls, d: Mapping[str, Any], where: str = "checkpoint") -> ENS3:
        """Rebuild a run from state_dict() output (e.g. after a JSON round trip)."""
        if not isinstance(d, Mapping) or d.get("format") != STATE_FORMAT:
            raise UserError(f"{where}: not an ENS3 state (format {STATE_FORMAT!r} expected)")
        if d.get("version") != STATE_VERSION:
            raise UserError(
                f"{where}: unsupported state version {d.get('version')!r} "
                f"(expected {STATE_VERSION}); resume with the ens3-mj version that wrote it"
            )
        try:
            config = ENS3Config.from_mapping(d["config"], where=f"{where} config")
            obj = cls(config, d["inputs"], d["outputs"], d["seed"])
            generation = d["generation"]
            if isinstance(generation, bool) or not isinstance(generation, int) or generation < 0:
                raise UserError(f"{where}: generation must be a whole number >= 0")
            obj.generation = generation
            try:
                obj.rng.bit_generator.state = d["rng"]
            except (TypeError, ValueError, KeyError) as exc:
                raise UserError(f"{where}: bad random generator state ({exc})") from None
            obj._population = [
                (Genome.from_dict(e["genome"], f"{where} population {k}"), bool(e["protected"]))
                for k, e in enumerate(d["population"])
            ]
            if not obj._population:
                raise UserError(f"{where}: empty population")
            pending = d.get("pending")
            if pending is not None:
                obj._pending = {
                    "episode_seed": int(pending["episode_seed"]),
                    "genomes": [
                        Genome.from_dict(g, f"{where} pending {k}")
                        for k, g in enumerate(pending["genomes"])
                    ],
                    "protected": [bool(p) for p in pending["protected"]],
                }
        except (KeyError, TypeError) as exc:
            raise UserError(
                f"{where}: malformed state ({type(exc).__name__}: {exc}); "
                "use a checkpoint written by ENS3.state_dict()"
            ) from None
        return obj
