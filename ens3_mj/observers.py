"""Evolution's side concerns as observers of the loop (neat-python's reporters): the loop in
`evolve.evolve` asks, evaluates, tells and picks the winner; what happens with a finished
generation (the run folder written, the recording and its replays, the progress line) is an
`Observer` that `evolve` wires in, in that order, and that the loop does not know.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from .ens3.algorithm import GenerationResult
from .errors import UserError
from .rundir import RunDir


@dataclass
class Generation:
    """One finished generation, as the observers see it."""

    result: GenerationResult
    row: dict[str, Any]        # its history.csv row
    wall_s: float              # ask to pick, seconds
    seed: int                  # the generation's episode seed
    population: int            # genomes evaluated
    best: dict[str, Any]       # the run's winner so far (validated when validation is on)
    best_train: dict[str, Any]  # the highest training score so far (the paper's pick)
    validated: bool            # best and best_train are kept apart (validation on)
    state: dict[str, Any]      # the algorithm's state after tell (the checkpoint's)
    remaining: int             # generations still to run


class Observer(Protocol):
    def generation_done(self, g: Generation) -> None: ...

    def close(self) -> None: ...


def writing(run: RunDir, what: str, write: Callable[..., Any], *args: Any) -> None:
    """Run `write`; a full disk or a read-only folder is one line (the checkpoint on disk
    stays the last complete one: it is written last, atomically)."""
    try:
        write(*args)
    except OSError as exc:
        kept = ("; the checkpoint of the last finished generation is intact: free space and "
                f"continue with resume={run.path}") if run.checkpoint.exists() else ""
        raise UserError(f"cannot write {what} in {run.path} ({exc.strerror or exc}){kept}"
                        ) from None


class RunWriter:
    """history.csv, timing.csv, the generation's genome, best.json (and best_train.json) and,
    last and atomically, the checkpoint."""

    def __init__(self, run: RunDir, history: list[dict], timing: list[dict]) -> None:
        self.run, self.history, self.timing = run, history, timing

    def generation_done(self, g: Generation) -> None:
        r = g.result
        self.history.append(g.row)
        self.timing.append({"generation": r.generation, "wall_s": f"{g.wall_s:.3f}",
                            "evals_per_s": f"{g.population / g.wall_s:.2f}"})
        writing(self.run, f"generation {r.generation}", self.run.write_generation,
                self.history, self.timing, r, g.best, g.state,
                g.best_train if g.validated else None)

    def close(self) -> None:
        pass


class RecordingObserver:
    """The generation into the Rerun recording, and a replay of its best when one is due."""

    def __init__(self, recorder: Any, replays: Any) -> None:
        self.recorder, self.replays = recorder, replays

    def generation_done(self, g: Generation) -> None:
        self.recorder.log_generation(g.result, g.wall_s)
        if self.replays is not None and self.recorder.replay_due(g.result.generation):
            self.replays.submit(g.result.generation, g.result.best_genome, g.seed)

    def close(self) -> None:
        if self.replays is not None:
            self.replays.close()
        self.recorder.close()


class ProgressLine:
    """A line per generation with the speed and the ETA (`runinfo.progress_line`)."""

    def __init__(self, generations: int, emit: Callable[[str], None]) -> None:
        self.generations, self.emit = generations, emit
        self.t_start, self.done = time.perf_counter(), 0

    def generation_done(self, g: Generation) -> None:
        from . import runinfo

        self.done += 1
        per_gen = (time.perf_counter() - self.t_start) / self.done
        self.emit(runinfo.progress_line(g.row, self.generations, g.population / g.wall_s,
                                        per_gen * g.remaining))

    def close(self) -> None:
        pass
