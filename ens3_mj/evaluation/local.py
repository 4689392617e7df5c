"""Population evaluation in this process, one batch: the reference the parallel evaluators
must equal."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

from ..config import TaskSpec
from ..ens3.genome import Genome
from .engine import DEFAULT_SLOTS, Lockstep
from .pool import _maxrss_kb
from .results import EvalResult, RolloutResult, _finished, evaluations


class LocalEvaluator:
    """Evaluate in this process: the reference the parallel evaluators must equal."""

    def __init__(self, spec: TaskSpec, noise: bool = True, slots: int = DEFAULT_SLOTS) -> None:
        self.engine = Lockstep(spec, noise=noise, slots=slots)
        self.progress: Callable[[int], None] | None = None  # called with rollouts finished

    def run(self, genomes: Sequence[Genome], seed: int | Sequence[int]) -> list[RolloutResult]:
        return _finished(self.engine.run(genomes, seed, progress=self.progress), seed)

    def evaluate(self, genomes: Sequence[Genome], seed: int | Sequence[int]
                 ) -> list[EvalResult]:
        return evaluations(self.run(genomes, seed))

    def stats(self) -> list[dict]:
        return [{"pid": os.getpid(), "maxrss_kb": _maxrss_kb()}]

    def close(self) -> None:
        pass
