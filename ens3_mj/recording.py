"""Recording evolution to Rerun (RUN_DIR/recording.rrd, a spawned viewer, or a running one).

`make_recorder(cfg, spec, run_dir, resumed)` returns an object with:
  wants_replays: bool             -- whether evolve should replay the best of a generation
  replay_due(generation) -> bool  -- replay this generation's best (log.replay_every)
  log_generation(result, row, wall_s, replay) -- one finished generation; `replay` is a
                                     RolloutResult with trace, or None
  close()
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .config import TaskSpec


class NullRecorder:
    """log=none: record nothing."""

    wants_replays = False

    def replay_due(self, generation: int) -> bool:
        return False

    def log_generation(self, result, row, wall_s, replay) -> None:
        pass

    def close(self) -> None:
        pass


def make_recorder(cfg: dict[str, Any], spec: TaskSpec, run_dir: Path, resumed: bool = False):
    log = cfg.get("log") or {}
    if not (log.get("rrd") or log.get("spawn") or log.get("connect")):
        return NullRecorder()
    return NullRecorder()  # replaced by the Rerun recorder
