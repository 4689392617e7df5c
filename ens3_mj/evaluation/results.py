"""What an evaluation gives back: the result of one rollout, the score of a failed one and the
warning it logs, shared by the engine and every evaluator."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..config import TaskSpec
from ..errors import UserError

log = logging.getLogger("ens3_mj.evaluation")  # the package: its modules log as one


def worst_fitness(spec: TaskSpec) -> float:
    """Score of a failed rollout: the lowest fitness the task can give."""
    if spec.experiment == "obstacle":
        return -2.0 * spec.steps
    return 0.0


@dataclass(frozen=True)
class EvalResult:
    """What an evaluator gives the algorithm loop for one genome: its task fitness (the
    episode's score; the algorithm subtracts its own size costs) and how the episode went."""

    fitness: float
    steps: int  # control steps run (fewer than the task's when a collision ended it)
    collided: bool
    failed: bool = False  # numerically unstable: scored worst_fitness


@dataclass
class RolloutResult:
    fitness: float
    steps: int
    collided: bool
    failed: bool = False
    start_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    trace: dict[str, np.ndarray] = field(default_factory=dict)

    def evaluation(self) -> EvalResult:
        """The part the algorithm loop uses (no trace, no start pose)."""
        return EvalResult(float(self.fitness), int(self.steps), bool(self.collided),
                          bool(self.failed))


def _warn_failed(result: RolloutResult, seed: int) -> None:
    log.warning("rollout went numerically unstable (non-finite physics, network outputs or "
                "fitness) at step %d (seed %d); scored as failed (fitness %g)", result.steps,
                seed, result.fitness)


def evaluations(results: Sequence[RolloutResult]) -> list[EvalResult]:
    return [r.evaluation() for r in results]


class WorkersDied(UserError, RuntimeError):
    """Evaluation workers keep dying (out of memory, killed): one line, exit 2."""


def _finished(results: Sequence[RolloutResult | None], seed: int | Sequence[int]
              ) -> list[RolloutResult]:
    """The collected results in genome order, with a warning for each failed rollout."""
    out = [r for r in results if r is not None]
    seeds = [seed] * len(out) if isinstance(seed, int) else list(seed)
    for r, s in zip(out, seeds, strict=False):
        if r.failed:
            _warn_failed(r, int(s))
    return out
