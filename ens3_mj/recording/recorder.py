"""The recorders evolve writes to: NullRecorder (log=none) and RerunRecorder, which records
each finished generation and the replays evolve hands it; `make_recorder` picks one."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..config import TaskSpec
from ..defaults import default
from ..errors import UserError, clip, skip_exit_handlers
from ..rundir import HistoryRow
from . import entities as E
from .blueprint import default_blueprint
from .drawing import log_episode, log_evolution_styles, log_network, log_scene, replay_line
from .stream import (
    APP_ID,
    close_stream,
    compact_recording,
    open_stream,
    recording_parts,
    recording_path,
    repair_recording,
    run_recording_id,
    set_index,
)

if TYPE_CHECKING:
    import rerun as rr

    from ..ens3.algorithm import GenerationResult
    from ..evaluation import RolloutResult


class NullRecorder:
    """log=none: record nothing."""

    replay_every = 0

    def replay_due(self, generation: int) -> bool:
        return False

    def log_generation(self, result: GenerationResult, wall_s: float) -> None:
        pass

    def log_replay(self, generation: int, replay: RolloutResult) -> None:
        pass

    def close(self) -> None:
        pass


def _log_int(log_cfg: dict[str, Any], key: str, minimum: int) -> int:
    """log.`key`, a whole number >= minimum; tasks/_defaults.yaml's when the config lacks it."""
    v = log_cfg.get(key, default(f"log.{key}"))
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise UserError(f"log.{key}={v!r} must be a whole number >= {minimum}")
    return v


def check_log_config(cfg: dict[str, Any]) -> None:
    """log.replay_every and log.replay_stride are whole numbers (>= 0, >= 1): checked before
    the run folder is written."""
    log_cfg = cfg.get("log") or {}
    _log_int(log_cfg, "replay_every", 0)
    _log_int(log_cfg, "replay_stride", 1)


#: the longest a flush may wait for its sink (s)
FLUSH_TIMEOUT_S = 10.0


class RecordingFailed(UserError):
    """A sink that stopped taking data mid-run (a full disk, a file-size limit, a viewer that
    went away): the run ends with one line; the checkpoint, written before the recording,
    stays the last finished generation's."""


class RerunRecorder:
    """Streams one run's evolution, and the replays evolve hands it, to Rerun.

    The file is flushed after every generation and every replay, so a run killed at any point
    leaves a recording that holds everything up to its last generation; it only lacks the
    footer, which the resume adds back (`repair_recording`) before it writes the next part.
    A run that ends (or is interrupted with Ctrl-C) compacts its file (`compact_recording`)."""

    def __init__(self, cfg: dict[str, Any], spec: TaskSpec, run_dir: Path,
                 resumed: bool = False) -> None:
        log_cfg = cfg.get("log") or {}
        self.spec = spec
        self.stride = spec.steps + 1
        self.replay_every = _log_int(log_cfg, "replay_every", 0)
        self.sample_every = _log_int(log_cfg, "replay_stride", 1)
        self.last_generation = int(cfg["generations"]) - 1
        self.path = recording_path(run_dir, resumed) if log_cfg.get("rrd") else None
        self._summaries: dict[int, list[str]] = {}
        self._rec: rr.RecordingStream | None = None
        self._error: BaseException | None = None
        self.run_dir = Path(run_dir)
        self.failed: RecordingFailed | None = None  # the first sink failure, kept for the loop
        self._recorded = -1  # the last generation the recording holds
        self._flushing = threading.Lock()
        args = (cfg, run_dir, resumed, bool(log_cfg.get("spawn")), log_cfg.get("connect"))
        if args[3] or args[4]:  # a viewer that cannot be reached fails here, before any work
            self._open(*args)
            self._opening = None
        else:  # importing Rerun (~0.5 s) overlaps the start of the evaluation workers
            self._opening = threading.Thread(target=self._open_quietly, args=args,
                                             name="ens3-mj-recording", daemon=True)
            self._opening.start()

    def _open(self, cfg: dict[str, Any], run_dir: Path, resumed: bool, spawn: bool,
              connect: str | None) -> None:
        if self.path is not None and resumed:
            for part in recording_parts(run_dir):
                if part != self.path:
                    repair_recording(part)
        rec = open_stream(APP_ID, run_recording_id(cfg, run_dir), self.path, spawn=spawn,
                          connect=connect, blueprint=default_blueprint(self.spec, E.GENERATION))
        rec.send_recording_name(f"{self.spec.name} {Path(run_dir).name}")
        log_scene(rec, self.spec)
        log_evolution_styles(rec)
        rec.flush()
        self._rec = rec

    def _open_quietly(self, *args: Any) -> None:
        try:
            self._open(*args)
        except BaseException as exc:  # noqa: BLE001 - raised again on the first use
            self._error = exc

    @property
    def rec(self) -> rr.RecordingStream:
        """The stream, once it is open (waits for the opening thread)."""
        opening = self._opening
        if opening is not None:
            opening.join()
        if self._error is not None:
            raise self._error
        assert self._rec is not None
        return self._rec

    def replay_due(self, generation: int) -> bool:
        """Whether generation's best is replayed into the recording: every log.replay_every-th
        generation and the last one."""
        return self.replay_every > 0 and (generation % self.replay_every == 0
                                          or generation == self.last_generation)

    def log_generation(self, result: GenerationResult, wall_s: float) -> None:
        """Statistics, best network and summary of one generation, on the generation timeline
        (the network and summary also at the first step of its replay)."""
        with self._sink(f"generation {result.generation}"):
            self._log_generation(result, wall_s)
        self._recorded = result.generation

    def _log_generation(self, result: GenerationResult, wall_s: float) -> None:
        import rerun as rr

        rec, g = self.rec, result.generation
        row = HistoryRow.from_result(result)  # the statistics as history.csv has them
        median, mean_hidden, mean_synapses = row.median_fitness, row.mean_hidden, row.mean_synapses
        best_hidden, best_synapses = int(row.best_hidden), int(row.best_synapses)
        evals = result.population_size / wall_s if wall_s > 0 else float("nan")
        scalars = {
            "fitness/best": float(result.best_fitness),
            "fitness/mean": float(result.mean_fitness),
            "fitness/median": median,
            "size/best_hidden": float(best_hidden),
            "size/mean_hidden": mean_hidden,
            "size/best_synapses": float(best_synapses),
            "size/mean_synapses": mean_synapses,
            "population": float(result.population_size),
            "evals_per_s": evals,
        }
        rec.reset_time()
        rec.set_time(E.GENERATION, sequence=g)  # the statistics: generation axis only
        for name, value in scalars.items():
            rec.log(E.evolution(name), rr.Scalars(value))
        set_index(rec, E.GENERATION, g, g * self.stride)
        log_network(rec, result.best_genome)
        lines = [f"### generation {g}",
                 f"**best** {result.best_fitness:.1f} (task {result.best_task_fitness:.1f}) · "
                 f"mean {result.mean_fitness:.1f} · median {median:.1f}",
                 "",
                 f"**population** {result.population_size} · **best net** {best_hidden} "
                 f"hidden / {best_synapses} synapses · mean {mean_hidden:.1f} / "
                 f"{mean_synapses:.1f}",
                 "",
                 f"{evals:.1f} evaluations/s ({wall_s:.2f} s) · episode seed {result.episode_seed}"]
        if self.replay_due(g):
            self._summaries[g] = lines
            lines = [*lines, "", "**replay**: pending (evolve runs it beside the next generation)"]
        rec.log(E.SUMMARY, rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))
        rec.reset_time()
        self._flush()

    def log_replay(self, generation: int, replay: RolloutResult) -> None:
        """The replay of generation's best and the summary with its outcome (from any thread:
        Rerun's time context is per thread)."""
        try:
            with self._sink(f"the replay of generation {generation}"):
                self._log_replay(generation, replay)
        except RecordingFailed:
            pass  # on the replay thread: kept in self.failed, raised by the next generation

    def _log_replay(self, generation: int, replay: RolloutResult) -> None:
        import rerun as rr

        g = generation
        lines = self._summaries.pop(g, [f"### generation {g}"])
        set_index(self.rec, E.GENERATION, g, g * self.stride)
        text = "\n".join([*lines, "", replay_line(replay, self.spec)])
        self.rec.log(E.SUMMARY, rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
        log_episode(self.rec, self.spec, replay, E.GENERATION, g, g * self.stride,
                    every=self.sample_every)
        self.rec.reset_time()
        self._flush()

    def _flush(self) -> None:
        """One flush at a time, bounded: two threads flushing into a sink whose writer has
        died can wait forever in Rerun 0.41 (evolve's loop and the replay thread, seen under
        `ulimit -f`); a healthy file takes milliseconds, a slow viewer a few seconds."""
        with self._flushing:
            if self.failed is not None:
                raise self.failed
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT_S)

    @contextlib.contextmanager
    def _sink(self, what: str) -> Iterator[None]:
        """Rerun's sink errors (RuntimeError from its writer thread, OSError) as one
        RecordingFailed that says what is kept; after the first, nothing more is written."""
        if self.failed is not None:
            raise self.failed
        try:
            yield
        except RecordingFailed:
            raise
        except (RuntimeError, OSError) as exc:
            where = self.path if self.path is not None else "the Rerun viewer"
            kept = ("nothing of this run" if self._recorded < 0
                    else f"generations up to {self._recorded}")
            why = clip(str(exc), 80) or type(exc).__name__
            self.failed = RecordingFailed(
                f"the recording stopped at {what}: cannot write to {where} "
                f"({why}: a full disk, a file-size limit or a closed viewer?); it holds "
                f"{kept}, checkpoint.json the last finished generation: free space (or drop "
                f"log.connect) and continue with resume={self.run_dir}")
            raise self.failed from None

    def close(self) -> None:
        """Flush and close the recording (the file gets its footer), then compact it; a
        recording that failed is left as it is (its sink is gone)."""
        try:
            rec = self.rec
        except Exception:  # noqa: BLE001 - it never opened: nothing to close
            return
        if self.failed is not None:  # its writer is dead: disconnect(), Rerun's shutdown and
            skip_exit_handlers()  # the stream's drop at exit can wait for it forever (0.41)
            return
        close_stream(rec)
        if self.path is not None and self.path.is_file():
            compact_recording(self.path)


def make_recorder(cfg: dict[str, Any], spec: TaskSpec, run_dir: Path,
                  resumed: bool = False) -> NullRecorder | RerunRecorder:
    """The recorder log.* asks for (NullRecorder when nothing is to be recorded)."""
    log_cfg = cfg.get("log") or {}
    if not (log_cfg.get("rrd") or log_cfg.get("spawn") or log_cfg.get("connect")):
        return NullRecorder()
    return RerunRecorder(cfg, spec, Path(run_dir), resumed)
