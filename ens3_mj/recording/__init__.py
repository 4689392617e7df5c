"""Recording evolution to Rerun (RUN_DIR/recording.rrd, a spawned viewer, or a running one).

The recorder only records: evolve hands it each finished generation (`log_generation`) and,
for the generations `replay_due` names, the traced replay of that generation's best
(`log_replay`), which evolve runs itself beside the next generation (ens3_mj/evaluation/replays.py).

`make_recorder(cfg, spec, run_dir, resumed)` returns an object with:
  replay_every: int                        -- log.replay_every (0: no replays)
  replay_due(generation) -> bool           -- replay this generation's best
  log_generation(result, wall_s)           -- one finished generation (a GenerationResult)
  log_replay(generation, replay)           -- its replay (a traced RolloutResult), any thread
  close()

What is recorded, the entity paths and the timelines are described in docs/rerun.md. In short:
timeline `generation` carries the evolution statistics, the best network and the replayed path
of each generation; timeline `step` carries the replays step by step (every
`log.replay_stride`-th control step; played at 25 steps/s a replay runs at the robot's speed),
laid end to end: the replay of generation g occupies steps g * (steps + 1) ... g * (steps + 1)
+ its length, so one timeline holds every replay without two of them sharing a time, and a
step value tells its generation. The drawing functions (scene, network, episode) and the
blueprint are shared with `python -m ens3_mj.replay`.

The package: `entities` (every entity path and timeline, also used by replay and transfer),
`stream` (streams, viewers, .rrd files), `drawing` (scene, network, one episode), `blueprint`
(the viewer's layout), `recorder` (what evolve writes to). The names below are re-exported so
that `from ens3_mj.recording import X` keeps working.
"""

from __future__ import annotations

from . import entities
from .blueprint import default_blueprint
from .drawing import (
    COLLISION,
    COLLISION_TOLERANCE,
    GRAPH_SCALE,
    LAMP,
    MAX_WEIGHT_LABELS,
    MOTOR_COLORS,
    OBSTACLE,
    PATH,
    ROBOT,
    SERIES,
    START,
    WALL,
    collision_steps,
    log_episode,
    log_evolution_styles,
    log_network,
    log_scene,
    replay_line,
    sampled_steps,
)
from .recorder import (
    NullRecorder,
    RecordingFailed,
    RerunRecorder,
    check_log_config,
    make_recorder,
)
from .stream import (
    APP_ID,
    DEFAULT_PORT,
    FOOTER_MAGIC,
    REPLAY_APP_ID,
    TRANSFER_APP_ID,
    close_stream,
    compact_recording,
    has_footer,
    open_stream,
    recording_parts,
    recording_path,
    repair_recording,
    rerun_binary,
    run_recording_id,
    set_index,
    spawn_viewer,
    viewer_command,
)

__all__ = [
    "APP_ID", "COLLISION", "COLLISION_TOLERANCE", "DEFAULT_PORT", "FOOTER_MAGIC", "GRAPH_SCALE",
    "LAMP", "MAX_WEIGHT_LABELS", "MOTOR_COLORS", "OBSTACLE", "PATH", "REPLAY_APP_ID", "ROBOT",
    "SERIES", "START", "TRANSFER_APP_ID", "WALL", "NullRecorder", "RerunRecorder",
    "check_log_config", "close_stream", "collision_steps", "compact_recording",
    "default_blueprint", "entities", "has_footer", "log_episode", "log_evolution_styles",
    "RecordingFailed", "log_network", "log_scene", "make_recorder", "open_stream",
    "recording_parts",
    "recording_path", "repair_recording", "replay_line", "rerun_binary", "run_recording_id",
    "sampled_steps", "set_index", "spawn_viewer", "viewer_command",
]
