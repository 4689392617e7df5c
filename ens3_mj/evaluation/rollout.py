"""Single rollouts: one genome from one start, or from several starts stepped as one batch
(replays, analysis, the transfer check and tests)."""

from __future__ import annotations

from collections.abc import Sequence

import mujoco

from ..config import TaskSpec
from ..ens3.genome import Genome
from .engine import Lockstep
from .results import RolloutResult, _finished, _warn_failed


class Rollout:
    """Roll genomes out one at a time on one compiled model (replays, analysis, tests)."""

    def __init__(self, spec: TaskSpec, noise: bool = True, model: mujoco.MjModel | None = None):
        self.spec = spec
        self.engine = Lockstep(spec, model=model, noise=noise, slots=1)
        self.model = self.engine.model
        self.episode = self.engine.episode

    @property
    def data(self) -> mujoco.MjData:
        """The MjData the rollouts run on (it holds the last rollout's final state)."""
        return self.engine.slots[0].data

    def run(self, genome: Genome, seed: int, trace: bool = False) -> RolloutResult:
        """One episode of `genome` from the first episode of `ens3_mj.load(task, seed)`."""
        return _finished(self.engine.run([genome], seed, trace=trace), seed)[0]

    def run_starts(self, genome: Genome, seeds: Sequence[int], trace: bool = False
                   ) -> list[RolloutResult]:
        """`run(genome, seed)` for every seed, stepped together in one batch: the same numbers,
        about 1.6x faster than one by one with traces (`python -m ens3_mj.bench`)."""
        engine = self.engine
        engine.capacity = max(engine.capacity, len(seeds))  # slots are added as needed
        for k, seed in enumerate(seeds):
            engine.submit(k, genome, seed, trace)
        out = engine.drain(len(seeds))
        for res, seed in zip(out, seeds, strict=True):
            if res.failed:
                _warn_failed(res, seed)
        return out
