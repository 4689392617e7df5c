"""Replays of evolution's best genomes for the recording, run beside evolution.

A replay is one more full-length, traced episode of a generation's best genome on that
generation's episode seed (so it scores what evolution saw). Run in line it would keep every
evaluation worker idle while it lasts; here it runs on one background thread with its own
Rollout, overlapping the next generation's evaluation, during which evolve's main thread only
waits for the workers. Each result goes to `on_done(generation, result)` on that thread (the
recorder's `log_replay`: Rerun streams are thread-safe).
"""

from __future__ import annotations

import logging
import queue
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..config import TaskSpec
    from ..ens3.genome import Genome
    from .results import RolloutResult

log = logging.getLogger(__name__)


class BackgroundReplays:
    """Replays submitted by evolve, one at a time, on a daemon thread. At most `backlog`
    replays wait besides the one running (submit blocks beyond that, so replays never fall
    further behind evolution); close() finishes them all."""

    def __init__(self, spec: TaskSpec, on_done: Callable[[int, RolloutResult], None],
                 backlog: int = 1) -> None:
        self.spec = spec
        self.on_done = on_done
        self._jobs: queue.Queue = queue.Queue(maxsize=max(1, backlog))
        self._thread = threading.Thread(target=self._loop, name="ens3-mj-replays", daemon=True)
        self._thread.start()

    def submit(self, generation: int, genome: Genome, seed: int) -> None:
        """Replay `genome` (copied: evolution goes on changing its population) on `seed`."""
        if self._thread.is_alive():
            self._jobs.put((generation, genome.copy(), int(seed)))

    def close(self) -> None:
        """Wait for the outstanding replays."""
        if self._thread.is_alive():
            self._jobs.put(None)
            self._thread.join()

    def _loop(self) -> None:
        from .rollout import Rollout

        rollout = None
        while True:
            job = self._jobs.get()
            if job is None:
                return
            g, genome, seed = job
            try:
                if rollout is None:
                    rollout = Rollout(self.spec)
                self.on_done(g, rollout.run(genome, seed, trace=True))
            except Exception:  # noqa: BLE001 - a failed replay must not end the run
                log.exception("replay of generation %d failed; the recording lacks it", g)
