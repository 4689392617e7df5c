"""The evaluation protocol: how many episodes score an individual, and how a run's winner is
picked. The paper scores every individual on one episode, shared by the generation, and keeps
the highest score; both are the defaults' special cases here (episodes=1; validation off).

- `Episodes` wraps any Evaluator: each genome runs K episodes (the generation's own seed
  first, then K - 1 seeds drawn from it), the same K for the whole generation (common random
  numbers), aggregated by mean, min or median. The K episodes are K jobs like any other, so
  they run in parallel across the workers and each equals the composer task's episode.
- `Validator` re-scores a generation's top few on a fixed set of V episodes whose seeds lie
  outside the range training seeds are drawn from, so the run's winner is the best by an
  estimate that selection did not see (the highest single-episode score is a winner's-curse
  pick). Scores are cached by genome: an unchanged elite is not run again.
"""

from __future__ import annotations

import hashlib
import json
import statistics
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import MAX_EPISODES, MAX_VALIDATION  # noqa: F401 - the limits, re-exported
from ..ens3.algorithm import SEED_LIMIT
from ..ens3.genome import Genome
from .results import EvalResult

#: How the K episodes of one individual make its fitness.
AGGREGATES: dict[str, Callable[[Sequence[float]], float]] = {
    "mean": statistics.fmean,
    "min": min,
    "median": statistics.median,
}

#: Validation episode k runs on the environment seed VALIDATION_BASE + k: training seeds are
#: drawn from [0, SEED_LIMIT), the analysis' fresh starts count up from small seeds, so the
#: validation set shares no episode with either (and stays below 2**32, numpy's seed limit).
VALIDATION_BASE = SEED_LIMIT + 1_000_000


def training_seeds(seed: int, episodes: int) -> list[int]:
    """The K episode seeds of a generation whose own seed is `seed`: `seed` first (K = 1 is
    the paper's protocol), then K - 1 draws from a PCG64 stream keyed by it, from the same
    range as the generation seeds."""
    if episodes <= 1:
        return [int(seed)]
    rng = np.random.Generator(np.random.PCG64([int(seed), 0xE915]))
    return [int(seed), *(int(s) for s in rng.integers(0, SEED_LIMIT, episodes - 1))]


def validation_seeds(episodes: int) -> list[int]:
    """The fixed validation set: the same V episodes for every run and generation."""
    return [VALIDATION_BASE + k for k in range(episodes)]


def aggregate(results: Sequence[EvalResult], how: str) -> EvalResult:
    """One individual's result from its episodes: fitness aggregated, steps summed, collided
    or failed if any episode was."""
    return EvalResult(float(AGGREGATES[how]([r.fitness for r in results])),
                      sum(int(r.steps) for r in results), any(r.collided for r in results),
                      any(r.failed for r in results))


@dataclass(frozen=True)
class ProtocolConfig:
    """The protocol keys of a run config (absent in runs made before them: the paper's)."""

    episodes: int = 1
    aggregate: str = "mean"
    validation_episodes: int = 0
    validation_top: int = 1

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> ProtocolConfig:
        val = cfg.get("validation") or {}
        return cls(int(cfg.get("episodes", 1)), str(cfg.get("episodes_aggregate", "mean")),
                   int(val.get("episodes", 0)), int(val.get("top", 1)))

    def describe(self) -> str:
        """One line for the headline and the recording."""
        k = (f"{self.episodes} episodes per evaluation ({self.aggregate})" if self.episodes > 1
             else "1 episode per evaluation")
        v = (f"winner validated on {self.validation_episodes} fixed episodes (top "
             f"{self.validation_top})" if self.validation_episodes else
             "winner = the highest training score")
        return f"{k}; {v}"


class Episodes:
    """An Evaluator whose `evaluate` scores each genome on K episodes (see the module)."""

    def __init__(self, evaluator: Any, episodes: int = 1, how: str = "mean") -> None:
        self.evaluator = evaluator
        self.episodes = max(1, int(episodes))
        self.how = how

    def evaluate(self, genomes: Sequence[Genome], seed: int) -> list[EvalResult]:
        if self.episodes == 1:
            return self.evaluator.evaluate(genomes, seed)
        return self.score(genomes, training_seeds(seed, self.episodes), self.how)

    def score(self, genomes: Sequence[Genome], seeds: Sequence[int], how: str = "mean"
              ) -> list[EvalResult]:
        """Each genome on every seed of `seeds` (one job per pair), aggregated by `how`."""
        k = len(seeds)
        jobs = [g for g in genomes for _ in range(k)]
        res = self.evaluator.evaluate(jobs, [int(s) for s in seeds] * len(genomes))
        return [aggregate(res[i * k:(i + 1) * k], how) for i in range(len(genomes))]

    def __getattr__(self, name: str) -> Any:  # run, stats, close: the wrapped evaluator's
        return getattr(self.evaluator, name)


def genome_key(genome: Genome) -> str:
    """A fingerprint of what a genome computes (its meta block left out)."""
    d = genome.to_dict()
    d.pop("meta", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class Validated:
    """A generation's validated pick: which genome (index in the population), its validation
    score (mean task fitness over the V episodes, less the algorithm's size costs) and every
    scored candidate's (index, score)."""

    index: int
    fitness: float
    task_fitness: float
    candidates: tuple[tuple[int, float], ...]


class Validator:
    """Re-scores a generation's `top` best (by training fitness) on the fixed validation set
    and picks the best of them; the scores are cached by genome."""

    def __init__(self, episodes: Episodes, n: int, top: int = 1,
                 costs: tuple[float, float] = (0.0, 0.0)) -> None:
        self.episodes = episodes
        self.seeds = validation_seeds(n)
        self.top = max(1, int(top))
        self.costs = costs
        self.cache: dict[str, float] = {}
        self.runs = 0  # validation episodes actually run (the cost, for the bench and tests)

    def pick(self, genomes: Sequence[Genome], fitness: Sequence[float]) -> Validated:
        order = sorted(range(len(genomes)), key=lambda i: (-fitness[i], i))[:self.top]
        keys = [genome_key(genomes[i]) for i in order]
        todo = [i for i, k in zip(order, keys, strict=True) if k not in self.cache]
        todo_keys = list(dict.fromkeys(genome_key(genomes[i]) for i in todo))
        first = {genome_key(genomes[i]): i for i in reversed(todo)}
        if todo_keys:
            scored = self.episodes.score([genomes[first[k]] for k in todo_keys], self.seeds)
            self.runs += len(todo_keys) * len(self.seeds)
            for k, r in zip(todo_keys, scored, strict=True):
                self.cache[k] = r.fitness
        task = [self.cache[k] for k in keys]
        cn, cs = self.costs
        score = [t - cn * genomes[i].n_hidden - cs * genomes[i].n_synapses
                 for i, t in zip(order, task, strict=True)]
        j = max(range(len(order)), key=lambda j: (score[j], -j))  # ties: the better trained
        return Validated(order[j], float(score[j]), float(task[j]),
                         tuple(zip(order, score, strict=True)))
