"""Evaluation: genomes in, rollout results out, the same numbers however they are computed.

The package has one job per module: `engine` (the batched exact `Lockstep`), `rollout`
(single and multi-start rollouts), `results` (what a rollout gives back), `local` (this
process), `pool` (persistent worker processes with worker replacement) and `ray` (Ray actors;
Ray stays an optional import). `LocalEvaluator`, `PoolEvaluator` and `RayEvaluator` all
satisfy the `Evaluator` protocol and `make_evaluator(spec, workers, kind)` picks one. Results
depend only on (genome, seed), never on the worker count, the batch size or the order of
completion; they come back in the order of the genomes.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Protocol, runtime_checkable

from ..config import TaskSpec
from ..ens3.genome import Genome
from ..errors import UserError
from .engine import DEFAULT_SLOTS, Lockstep, SafeGrid, compile_model, network_inputs
from .local import LocalEvaluator
from .pool import DIE_ENV, PoolEvaluator, spec_to_config
from .ray import RAY_CONNECT_TIMEOUT, RAY_INIT_TIMEOUT, RayEvaluator, check_ray_address
from .results import EvalResult, RolloutResult, WorkersDied, worst_fitness
from .rollout import Rollout

__all__ = [
    "DEFAULT_SLOTS", "DIE_ENV", "RAY_CONNECT_TIMEOUT", "RAY_INIT_TIMEOUT", "EvalResult",
    "Evaluator",
    "LocalEvaluator", "Lockstep", "PoolEvaluator", "RayEvaluator", "Rollout", "RolloutResult",
    "SafeGrid", "WorkersDied", "check_ray_address", "compile_model", "default_workers",
    "make_evaluator", "network_inputs", "spec_to_config", "worst_fitness",
]


@runtime_checkable
class Evaluator(Protocol):
    """What the algorithm loop needs from an evaluator, wherever the rollouts run: `run` gives
    each genome's RolloutResult (with its trace and start pose), `evaluate` the EvalResult the
    algorithm's tell() takes (task fitness, steps, collision, failure); both in genome order.
    `seed` is one episode seed for all the genomes or a list with one per genome."""

    def run(self, genomes: Sequence[Genome], seed: int | Sequence[int]
            ) -> list[RolloutResult]: ...

    def evaluate(self, genomes: Sequence[Genome], seed: int | Sequence[int]
                 ) -> list[EvalResult]: ...

    def stats(self) -> list[dict]: ...

    def close(self) -> None: ...


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def make_evaluator(spec: TaskSpec, workers: int = 0, kind: str = "pool",
                   ray_address: str | None = None, noise: bool = True,
                   slots: int | None = None) -> Evaluator:
    """`workers=0` means one per core; `workers=1` evaluates in this process.

    `slots` is the number of episodes each process steps together (default DEFAULT_SLOTS; a
    pool worker holds at most its share of the generation).
    """
    n = default_workers() if workers <= 0 else workers
    if kind == "ray":
        return RayEvaluator(spec, n, ray_address, noise, slots)
    if kind != "pool":
        raise UserError(f"evaluator={kind!r} unknown; use evaluator=pool or evaluator=ray")
    if n == 1:
        return LocalEvaluator(spec, noise, slots or DEFAULT_SLOTS)
    return PoolEvaluator(spec, n, noise, slots)
