"""The algorithm protocol: what evolve's loop needs from any evolution algorithm.

An algorithm hands out genomes in the project's network format (so the fast evaluator and the
composer task run them unchanged), takes their task fitness back, and can write its whole
state, random generators included, as plain JSON, so a run resumed from checkpoint.json has
exactly the future of an uninterrupted one. ENS3 is the first entry; NEAT (neat-python) and
CMA-ES (cmaes) are the others (ens3_mj/algorithms/__init__.py holds the registry).
"""

from __future__ import annotations

import base64
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ..ens3.algorithm import SEED_LIMIT, GenerationResult, Scored, task_fitness_of
from ..ens3.genome import Genome
from ..errors import UserError
from ..rundir import RunDir


class Algorithm(Protocol):
    """One run's evolution state. ``generation`` counts the finished (told) generations."""

    generation: int

    @property
    def population_size(self) -> int:
        """How many genomes the coming ask() hands out."""

    def ask(self) -> tuple[int, list[Genome]]:
        """(episode seed, genomes to evaluate); asking twice before tell() gives the same."""

    def tell(self, task_fitness: Sequence[float] | Sequence[Scored]) -> GenerationResult:
        """Take one evaluation (EvalResult, or a plain task fitness) per asked genome and
        advance one generation."""

    def state_dict(self) -> dict[str, Any]:
        """The whole state as JSON-serialisable data (never pickle)."""


@dataclass(frozen=True)
class AlgorithmEntry:
    """A registry entry: how to start a run from the config and how to resume one."""

    name: str
    summary: str
    from_config: Callable[[dict[str, Any], list[str], list[str]], Algorithm]
    from_state_dict: Callable[[dict[str, Any], Mapping[str, Any]], Algorithm]
    #: every check of the algorithm's settings, without building it (evolve's check_config)
    check: Callable[[Mapping[str, Any]], None] = lambda cfg: None


# -- shared pieces for the comparison algorithms ---------------------------------------------

def own_episode_seed(seed: int, generation: int) -> int:
    """The episode seed of `generation` when no schedule is given: a draw from a PCG64 stream
    keyed by (seed, generation), from the same range as ENS3's."""
    rng = np.random.Generator(np.random.PCG64([int(seed), 0x5EED, int(generation)]))
    return int(rng.integers(0, SEED_LIMIT))


def episode_seed_of(seeds: Sequence[int] | None, seed: int, generation: int) -> int:
    """The episode seed of `generation`: from the `episodes_from` list when one is given (the
    same start poses as that run), otherwise drawn with `own_episode_seed`."""
    if seeds is None:
        return own_episode_seed(seed, generation)
    if generation >= len(seeds):
        raise UserError(f"episodes_from lists {len(seeds)} generations; "
                        f"generation {generation} has no episode seed")
    return seeds[generation]


def configured_episode_seeds(cfg: Mapping[str, Any]) -> list[int] | None:
    """The episode seeds `episodes_from` names (a finished run's), or None: drawn per generation."""
    src = cfg.get("episodes_from")
    return episode_seeds_from(src, int(cfg["generations"])) if src else None


def episode_seeds_from(run: str | Path, generations: int) -> list[int]:
    """The per-generation episode seeds of a finished run (its history.csv), for a comparison
    with the same start poses and noise as that run."""
    rd = RunDir(run)
    path = rd.history_file
    if not path.is_file():
        raise UserError(f"episodes_from={run}: {path} not found; give a run folder that "
                        "holds a history.csv")
    try:
        rows = rd.history_rows()
        seeds = [int(r["episode_seed"]) for r in rows]
    except (KeyError, ValueError, OSError) as exc:
        raise UserError(f"episodes_from={run}: {path} unreadable ({exc}); give a run folder "
                        "written by ens3_mj.evolve") from None
    if [int(r["generation"]) for r in rows] != list(range(len(rows))):
        raise UserError(f"episodes_from={run}: {path} does not list generations 0..n-1")
    if len(seeds) < generations:
        raise UserError(f"episodes_from={run} has episode seeds for {len(seeds)} generations, "
                        f"generations={generations} needs {generations}; finish that run first")
    return seeds[:generations]


def check_section(section: Any, defaults: Mapping[str, Any], where: str) -> dict[str, Any]:
    """A config section as a dict with the defaults' keys and types; one line on a bad key."""
    if section is None:
        section = {}
    if not isinstance(section, Mapping):
        raise UserError(f"{where} must be a mapping of settings, got {section!r}")
    unknown = [str(k) for k in section if k not in defaults]
    if unknown:
        raise UserError(f"{where}.{unknown[0]} is not a setting; valid keys: "
                        f"{', '.join(defaults)}")
    out = dict(defaults)
    for key, value in section.items():
        d = defaults[key]
        ok = (isinstance(value, bool) if isinstance(d, bool)
              else isinstance(value, int) and not isinstance(value, bool) if isinstance(d, int)
              else isinstance(value, int | float) and not isinstance(value, bool)
              and math.isfinite(value) if isinstance(d, float)
              else isinstance(value, str))
        if not ok:
            raise UserError(f"{where}.{key}={value!r} must be a {type(d).__name__} like "
                            f"{d!r}")
        out[key] = float(value) if isinstance(d, float) else value
    return out


def costs_of(cfg: Mapping[str, Any]) -> tuple[float, float]:
    """(neuron cost, synapse cost): the same fitness costs for every algorithm."""
    c = cfg.get("costs") or {}
    return float(c.get("neuron", 0.0)), float(c.get("synapse", 0.0))


def make_result(generation: int, episode_seed: int, task: Sequence[float] | Sequence[Scored],
                genomes: list[Genome], costs: tuple[float, float]) -> GenerationResult:
    """The GenerationResult of one evaluated population (history row, recording, best), from
    the evaluator's results (EvalResult) or plain task fitnesses."""
    task_arr, steps, collided = task_fitness_of(task)
    if task_arr.shape != (len(genomes),):
        raise ValueError(f"tell() needs one fitness per genome ({len(genomes)}), got shape "
                         f"{task_arr.shape}")
    if np.isnan(task_arr).any():
        raise ValueError("a fitness is NaN; the evaluator must return numbers")
    n_hidden = [g.n_hidden for g in genomes]
    n_syn = [g.n_synapses for g in genomes]
    fitness = task_arr - costs[0] * np.asarray(n_hidden) - costs[1] * np.asarray(n_syn)
    best = int(np.argmax(fitness))  # the first of equal bests
    return GenerationResult(
        generation=generation, episode_seed=episode_seed, task_fitness=task_arr.tolist(),
        fitness=fitness.tolist(), protected=[False] * len(genomes), n_hidden=n_hidden,
        n_synapses=n_syn, best_index=best, best_genome=genomes[best].copy(),
        population_size=len(genomes), next_population_size=len(genomes),
        offspring=[], variation={}, steps=steps, collided=collided)


# -- exact JSON for library state ------------------------------------------------------------

def encode(obj: Any) -> Any:
    """Plain JSON data for numpy arrays and scalars, tuples and dicts, bit-exact (arrays and
    numpy scalars as base64 of their bytes, so NaN, inf and uninitialised memory survive)."""
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {"__ndarray__": base64.b64encode(a.tobytes()).decode("ascii"),
                "dtype": a.dtype.str, "shape": list(a.shape)}
    if isinstance(obj, np.generic):
        return {"__npscalar__": base64.b64encode(obj.tobytes()).decode("ascii"),
                "dtype": obj.dtype.str}
    if isinstance(obj, float):
        return {"__float__": obj.hex()}
    if isinstance(obj, tuple):
        return {"__tuple__": [encode(v) for v in obj]}
    if isinstance(obj, list):
        return [encode(v) for v in obj]
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError("encode: only str-keyed dicts are supported")
        return {"__dict__": {k: encode(v) for k, v in obj.items()}}
    raise TypeError(f"encode: cannot serialise {type(obj).__name__}")


def decode(obj: Any) -> Any:
    """The inverse of encode()."""
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if "__ndarray__" in obj:
        raw = base64.b64decode(obj["__ndarray__"])
        return np.frombuffer(raw, dtype=np.dtype(obj["dtype"])).reshape(obj["shape"]).copy()
    if "__npscalar__" in obj:
        raw = base64.b64decode(obj["__npscalar__"])
        return np.frombuffer(raw, dtype=np.dtype(obj["dtype"]))[0]
    if "__float__" in obj:
        return float.fromhex(obj["__float__"])
    if "__tuple__" in obj:
        return tuple(decode(v) for v in obj["__tuple__"])
    if "__dict__" in obj:
        return {k: decode(v) for k, v in obj["__dict__"].items()}
    raise TypeError(f"decode: unknown object {sorted(obj)}")
