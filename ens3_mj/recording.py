"""Recording evolution to Rerun (RUN_DIR/recording.rrd, a spawned viewer, or a running one).

The recorder only records: evolve hands it each finished generation (`log_generation`) and,
for the generations `replay_due` names, the traced replay of that generation's best
(`log_replay`), which evolve runs itself beside the next generation (ens3_mj/replays.py).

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
step value tells its generation. The functions below the recorder (scene, network, episode,
blueprint) are shared with `python -m ens3_mj.replay`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import socket
import statistics
import subprocess
import sys
import threading
import time
import urllib.parse
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import netdraw
from .config import TaskSpec
from .errors import UserError
from .layout import circle
from .robot import dimensions

if TYPE_CHECKING:  # rerun takes half a second to import; log=none never pays for it
    import rerun as rr

    from .ens3.algorithm import GenerationResult
    from .ens3.genome import Genome
    from .evaluator import RolloutResult

log = logging.getLogger(__name__)

APP_ID = "ens3-mj"
REPLAY_APP_ID = "ens3-mj-replay"
DEFAULT_PORT = 9876
COLLISION_TOLERANCE = 0.0015  # m: centre closer than radius + this to a surface = contact
GRAPH_SCALE = 200.0  # netdraw units -> graph view units
MAX_WEIGHT_LABELS = 16  # more synapses than this: weights on hover only, the labels would pile up
FOOTER_MAGIC = b"RRF2FOOT"  # an .rrd file ends with its footer: this magic, a 4-byte version

# colours (RGB)
WALL = (150, 150, 150)
OBSTACLE = (110, 110, 110)
LAMP = (255, 200, 0)
PATH = (40, 120, 220)
START = (40, 170, 70)
COLLISION = (230, 30, 30)
ROBOT = (40, 120, 40)
SERIES = [(228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0),
          (166, 86, 40), (247, 129, 191), (90, 90, 90)]
MOTOR_COLORS = [(30, 150, 70), (200, 60, 160)]


# -- recorders -------------------------------------------------------------------------------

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


def _log_int(log_cfg: dict[str, Any], key: str, default: int, minimum: int) -> int:
    v = log_cfg.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise UserError(f"log.{key}={v!r} must be a whole number >= {minimum}")
    return v


def check_log_config(cfg: dict[str, Any]) -> None:
    """log.replay_every and log.replay_stride are whole numbers (>= 0, >= 1): checked before
    the run folder is written."""
    log_cfg = cfg.get("log") or {}
    _log_int(log_cfg, "replay_every", 5, 0)
    _log_int(log_cfg, "replay_stride", 5, 1)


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
        self.replay_every = _log_int(log_cfg, "replay_every", 5, 0)
        self.sample_every = _log_int(log_cfg, "replay_stride", 5, 1)
        self.last_generation = int(cfg["generations"]) - 1
        self.path = recording_path(run_dir, resumed) if log_cfg.get("rrd") else None
        self._summaries: dict[int, list[str]] = {}
        self._rec: rr.RecordingStream | None = None
        self._error: BaseException | None = None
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
                          connect=connect, blueprint=default_blueprint(self.spec, "generation"))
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
        import rerun as rr

        rec, g = self.rec, result.generation
        median = float(statistics.median(result.fitness))
        mean_hidden = float(statistics.fmean(result.n_hidden))
        mean_synapses = float(statistics.fmean(result.n_synapses))
        best_hidden = int(result.n_hidden[result.best_index])
        best_synapses = int(result.n_synapses[result.best_index])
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
        rec.set_time("generation", sequence=g)  # the statistics: generation axis only
        for name, value in scalars.items():
            rec.log(f"/evolution/{name}", rr.Scalars(value))
        _set_index(rec, "generation", g, g * self.stride)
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
        rec.log("/summary", rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN))
        rec.reset_time()
        rec.flush()

    def log_replay(self, generation: int, replay: RolloutResult) -> None:
        """The replay of generation's best and the summary with its outcome (from any thread:
        Rerun's time context is per thread)."""
        import rerun as rr

        g = generation
        lines = self._summaries.pop(g, [f"### generation {g}"])
        _set_index(self.rec, "generation", g, g * self.stride)
        text = "\n".join([*lines, "", replay_line(replay, self.spec)])
        self.rec.log("/summary", rr.TextDocument(text, media_type=rr.MediaType.MARKDOWN))
        log_episode(self.rec, self.spec, replay, "generation", g, g * self.stride,
                    every=self.sample_every)
        self.rec.reset_time()
        self.rec.flush()

    def close(self) -> None:
        """Flush and close the recording (the file gets its footer), then compact it."""
        try:
            rec = self.rec
        except Exception:  # noqa: BLE001 - it never opened: nothing to close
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


# -- files -----------------------------------------------------------------------------------

def recording_parts(run_dir: Path) -> list[Path]:
    """recording.rrd and recording_part2.rrd, _part3, ... of a run, in the order written."""
    run_dir = Path(run_dir)
    parts = [run_dir / "recording.rrd"] if (run_dir / "recording.rrd").is_file() else []
    n = 2
    while (run_dir / f"recording_part{n}.rrd").is_file():
        parts.append(run_dir / f"recording_part{n}.rrd")
        n += 1
    return parts


def recording_path(run_dir: Path, resumed: bool) -> Path:
    """recording.rrd, or on resume the first free recording_partN.rrd (N >= 2), so the file of
    the first session stays complete; all parts share one recording id."""
    first = Path(run_dir) / "recording.rrd"
    if not resumed or not first.exists():
        return first
    return Path(run_dir) / f"recording_part{len(recording_parts(run_dir)) + 1}.rrd"


def rerun_binary() -> str:
    """The `rerun` executable of the installed rerun-sdk (its wheel bundles it)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / "rerun"
        if exe.is_file():
            return str(exe)
    except ImportError:
        pass
    here = Path(sys.executable).parent / "rerun"
    return str(here) if here.exists() else "rerun"


def has_footer(path: Path) -> bool:
    """Whether the .rrd file ends with its footer (a file whose writer was killed does not)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            if fh.tell() < len(FOOTER_MAGIC) + 4:
                return False
            fh.seek(-(len(FOOTER_MAGIC) + 4), os.SEEK_END)
            return fh.read(len(FOOTER_MAGIC)) == FOOTER_MAGIC
    except OSError:
        return False


def _optimized(path: Path, why: str) -> bool:
    """Rewrite `path` with `rerun rrd optimize --continue-on-error` (chunks compacted, every
    complete message kept, a footer written) into a temporary file that then replaces it; the
    file stays as it was when that fails."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        r = subprocess.run([rerun_binary(), "rrd", "optimize", "--continue-on-error", str(path),
                            "-o", str(tmp)], capture_output=True, text=True, timeout=600,
                           env={**os.environ, "RERUN_APP_ONLY": "true"})
        ok = r.returncode == 0 and has_footer(tmp)
        err = r.stderr.strip().splitlines()[-1:] if not ok else []
    except (OSError, subprocess.SubprocessError) as exc:
        ok, err = False, [str(exc)]
    if not ok:
        tmp.unlink(missing_ok=True)
        log.warning("rerun: could not %s %s (%s)", why, path, " ".join(err)[-200:])
        return False
    os.replace(tmp, path)
    return True


def repair_recording(path: Path) -> bool:
    """Give a recording whose writer was killed (no footer, perhaps a torn last message) its
    footer back, keeping every complete message. True if it was repaired."""
    path = Path(path)
    if has_footer(path):
        return False
    if _optimized(path, "repair"):
        log.info("rerun: %s was cut off (killed run); rewrote it with its footer", path)
        return True
    return False


def compact_recording(path: Path) -> bool:
    """Merge the file's many small chunks (a few per entity and generation, as they were
    flushed) into a few large ones: the viewer, above all the web viewer, loads a file of
    few chunks several times faster. About 0.2 s for a 4 MB file."""
    return _optimized(Path(path), "compact")


# -- streams ---------------------------------------------------------------------------------

def run_recording_id(cfg: dict[str, Any], run_dir: Path) -> str:
    """The same id for every session of one run (so the viewer merges recording_part*.rrd):
    derived from what defines the experiment, not from what resume may change."""
    keep = {k: v for k, v in cfg.items()
            if k not in ("generations", "workers", "evaluator", "ray_address", "log", "out")}
    text = json.dumps(keep, sort_keys=True, default=str) + "|" + Path(run_dir).resolve().name
    return str(uuid.uuid5(uuid.NAMESPACE_URL, "ens3-mj:" + hashlib.sha256(
        text.encode()).hexdigest()))


def _reachable(url: str, timeout: float = 1.0) -> bool:
    u = urllib.parse.urlparse(url.replace("rerun+", "", 1).replace("rerun://", "http://", 1))
    host = u.hostname or "127.0.0.1"
    port = u.port or (443 if u.scheme == "https" else DEFAULT_PORT)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def viewer_command(port: int = DEFAULT_PORT) -> list[str]:
    """The viewer log.spawn starts: listening on 127.0.0.1 only (rerun's default is 0.0.0.0,
    which would offer the run to the whole network)."""
    return [rerun_binary(), "--port", str(port), "--bind", "127.0.0.1", "--memory-limit", "75%",
            "--hide-welcome-screen", "--expect-data-soon"]


def spawn_viewer(port: int = DEFAULT_PORT, wait_s: float = 10.0) -> bool:
    """Start `viewer_command(port)` detached and wait until it accepts connections."""
    proc = subprocess.Popen(viewer_command(port), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True, env={**os.environ, "RERUN_APP_ONLY": "true"})
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if _reachable(url, 0.3):
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.1)
    return False


def open_stream(app_id: str, recording_id: str | None, path: Path | None, spawn: bool = False,
                connect: str | None = None, blueprint: Any = None) -> rr.RecordingStream:
    """A recording stream to the file `path`, a spawned viewer and/or a running one at
    `connect`. A viewer that cannot be reached is a UserError here, before any work is done
    (an unreachable gRPC sink would otherwise stall every log call for seconds)."""
    import rerun as rr

    sinks: list[Any] = []
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(path)))
    rec = rr.RecordingStream(app_id, recording_id=recording_id)
    rec.set_log_time_enabled(False)  # no wall-clock timeline: a recording's times are its own
    rec.set_log_tick_enabled(False)
    if spawn:
        url = f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
        if not _reachable(url, 0.3) and not spawn_viewer(DEFAULT_PORT):
            raise UserError("log.spawn: the Rerun viewer did not start (no display on this "
                            "machine?); drop spawn=true and open the .rrd file with `rerun FILE`")
        sinks.append(rr.GrpcSink(url))
    if connect:
        if not str(connect).startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise UserError(f"log.connect={connect!r} is not a Rerun URL; use e.g. "
                            f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy")
        if not _reachable(str(connect)):
            raise UserError(f"log.connect: no Rerun viewer answers at {connect}; start one with "
                            "`rerun` first, or drop log.connect")
        sinks.append(rr.GrpcSink(str(connect)))
    rec.set_sinks(*sinks, default_blueprint=blueprint)
    return rec


def close_stream(rec: rr.RecordingStream) -> None:
    """Flush everything (the file gets its footer) and detach the sinks."""
    try:
        rec.flush(timeout_sec=10.0)
    except RuntimeError as exc:  # a viewer that went away must not fail the run
        log.warning("rerun: %s", exc)
    rec.disconnect()


def _set_index(rec: rr.RecordingStream, index: str, value: int, step: int) -> None:
    """Per-episode data sits at its index value and at the first step of its replay, so it
    shows on the `generation` (or `start`) timeline and on the step timeline alike."""
    rec.reset_time()
    rec.set_time(index, sequence=int(value))
    rec.set_time("step", sequence=int(step))


# -- static scene ----------------------------------------------------------------------------

def _rgba(rgb: tuple[int, int, int], alpha: int = 255) -> tuple[int, int, int, int]:
    return (*rgb, alpha)


def log_scene(rec: rr.RecordingStream, spec: TaskSpec) -> None:
    """Static: the arena (walls, obstacles, fixed lamps), the robot's body and sensor sites,
    and the styles of the behaviour plots."""
    import rerun as rr

    arena = spec.layout
    # Rerun's 2-D views put +y down; flip the whole arena so north is up, as in MuJoCo's top view
    rec.log("/arena", rr.Transform3D(mat3x3=np.diag([1.0, -1.0, 1.0])), static=True)
    walls, obstacles = arena.outlines()
    rec.log("/arena/walls", rr.LineStrips2D(walls, colors=[WALL], radii=[0.004]), static=True)
    if obstacles:
        rec.log("/arena/obstacles", rr.LineStrips2D(
            obstacles, colors=[OBSTACLE], radii=[0.003],
            labels=[ob.name for ob in arena.obstacles], show_labels=False),
            static=True)
    lamps = arena.lamps
    if lamps:
        if arena.lamp_motion is None:
            pos = [arena.lamp_position(i, 0.0)[:2] for i in range(len(lamps))]
            rec.log("/arena/lamps", rr.Points2D(pos, colors=[LAMP], radii=[0.015],
                                                labels=[lamp.name for lamp in lamps]),
                    static=True)
        else:
            r = arena.lamp_motion.radius
            rec.log("/arena/lamp_orbit", rr.LineStrips2D([circle(0.0, 0.0, r, 96)],
                                                         colors=[_rgba(LAMP, 90)], radii=[0.001]),
                    static=True)
    # the robot's body, in the robot frame (x forward, y left, metres)
    dims = dimensions()
    rec.log("/arena/robot/body", rr.LineStrips2D([circle(0.0, 0.0, dims.body_radius)],
                                                 colors=[ROBOT], radii=[0.0015]), static=True)
    rec.log("/arena/robot/heading", rr.Arrows2D(origins=[(0.0, 0.0)], vectors=[(0.022, 0.0)],
                                                colors=[ROBOT], radii=[0.0012]), static=True)
    wheel = (dims.wheel_radius, dims.wheel_half_width)
    rec.log("/arena/robot/wheels", rr.Boxes2D(centers=[(0.0, dims.wheel_y), (0.0, -dims.wheel_y)],
                                              half_sizes=[wheel] * 2,
                                              colors=[(30, 30, 30)]), static=True)
    sites = netdraw.sensor_sites()
    ir = [sites[f"ir{i}"][:2] for i in range(8)]
    rec.log("/arena/robot/ir", rr.Points2D(ir, radii=[0.0025], colors=[(70, 70, 70)],
                                           labels=[f"ir{i}" for i in range(8)],
                                           show_labels=False), static=True)
    if spec.uses_light:  # same sites as the IR sensors; drawn 5 mm inside so both show
        ls = [np.asarray(p) * (1 - 0.005 / math.hypot(*p)) for p in ir]
        rec.log("/arena/robot/ls", rr.Points2D(ls, radii=[0.002], colors=[(120, 100, 0)],
                                               labels=[f"ls{i}" for i in range(8)],
                                               show_labels=False), static=True)
    rec.log("/network_drawing/body", rr.LineStrips2D([_flip(netdraw.body_outline())],
                                                     colors=[(170, 170, 170)], radii=[0.006]),
            static=True)
    rec.log("/behaviour/proximity", rr.SeriesLines(names=[f"ir{i}" for i in range(8)],
                                                   colors=SERIES), static=True)
    if spec.uses_light:
        rec.log("/behaviour/light", rr.SeriesLines(names=[f"ls{i}" for i in range(8)],
                                                   colors=SERIES), static=True)
    rec.log("/behaviour/motors", rr.SeriesLines(names=["motor_left", "motor_right"],
                                                colors=MOTOR_COLORS), static=True)
    rec.log("/behaviour/reward", rr.SeriesLines(names=["reward"], colors=[(90, 90, 90)]),
            static=True)


def log_evolution_styles(rec: rr.RecordingStream) -> None:
    import rerun as rr

    styles = {"fitness/best": ("best", (215, 50, 40)), "fitness/mean": ("mean", (55, 126, 184)),
              "fitness/median": ("median", (77, 175, 74)),
              "size/best_hidden": ("best hidden", (140, 70, 200)),
              "size/mean_hidden": ("mean hidden", (200, 160, 230)),
              "size/best_synapses": ("best synapses", (255, 127, 0)),
              "size/mean_synapses": ("mean synapses", (255, 200, 140)),
              "population": ("population", (90, 90, 90)),
              "evals_per_s": ("evaluations / s", (40, 120, 220))}
    for name, (label, color) in styles.items():
        rec.log(f"/evolution/{name}", rr.SeriesLines(names=[label], colors=[color]), static=True)


# -- network ---------------------------------------------------------------------------------

def _flip(xy: Any) -> np.ndarray:
    """netdraw's y-up drawing -> Rerun's y-down 2-D views."""
    a = np.asarray(xy, dtype=float).reshape(-1, 2).copy()
    a[:, 1] *= -1
    return a


def _bias_label(n: netdraw.NodeDraw) -> str:
    """'motor_left b=-0.16' (ASCII sign, two decimals); the name alone when there is no bias."""
    return n.label if not n.bias else f"{n.label} b={n.bias:+.2f}"


def log_network(rec: rr.RecordingStream, genome: Genome, static: bool = False) -> None:
    """The genome as a graph (/network/graph: one node per neuron, labelled with its name, one
    edge per synapse; Rerun's graph edges carry no label or style, so the numbers are not put
    there) and as a drawing (/network_drawing): arrows coloured by sign and as wide as |weight|,
    one weight label per synapse (shown when there are at most MAX_WEIGHT_LABELS, else on
    hover) and the neurons with their biases."""
    import rerun as rr

    d = netdraw.draw(genome)
    nodes, edges = d.nodes, d.edges
    pos = _flip([(n.x, n.y) for n in nodes]) * GRAPH_SCALE
    rec.log("/network/graph",
            rr.GraphNodes([str(n.id) for n in nodes], positions=pos,
                          colors=[n.color for n in nodes], labels=[n.label for n in nodes],
                          radii=[netdraw.NODE_RADIUS * GRAPH_SCALE] * len(nodes),
                          show_labels=True),
            rr.GraphEdges([(str(e.source), str(e.target)) for e in edges], graph_type="directed"),
            static=static)
    # the drawing (Spatial2D): arrows for synapses, loops for self-connections
    straight = [e for e in edges if not e.is_self_loop]
    loops = [e for e in edges if e.is_self_loop]
    a = _flip([e.points[0] for e in straight])
    b = _flip([e.points[-1] for e in straight])
    rec.log("/network_drawing/synapses",
            rr.Arrows2D(origins=a, vectors=b - a, colors=[e.color for e in straight],
                        radii=[e.width / 2 for e in straight]), static=static)
    rec.log("/network_drawing/self_loops",
            rr.LineStrips2D([_flip(e.points) for e in loops], colors=[e.color for e in loops],
                            radii=[e.width / 2 for e in loops]), static=static)
    rec.log("/network_drawing/weights",
            rr.Points2D(_flip([e.label_pos for e in edges]), radii=[0.004],
                        colors=[e.color for e in edges],
                        labels=[f"{e.weight:+.2f}" for e in edges],
                        show_labels=len(edges) <= MAX_WEIGHT_LABELS), static=static)
    rec.log("/network_drawing/neurons",
            rr.Points2D(_flip([(n.x, n.y) for n in nodes]), radii=[netdraw.NODE_RADIUS],
                        colors=[n.color for n in nodes], labels=[_bias_label(n) for n in nodes],
                        show_labels=True), static=static)


# -- one replayed episode --------------------------------------------------------------------

def collision_steps(spec: TaskSpec, pose: np.ndarray, collided: bool) -> np.ndarray:
    """Steps at which the robot comes into contact with a wall or obstacle (the first step of
    each contact), from the replayed path; the last step when the episode ended in one."""
    touching = (spec.layout.clearance_many(pose[:, :2])
                < dimensions().body_radius + COLLISION_TOLERANCE)
    starts = np.flatnonzero(touching & ~np.concatenate([[False], touching[:-1]]))
    if collided and not starts.size:
        starts = np.array([len(pose) - 1])
    return starts


def _rgba_u32(r: np.ndarray, g: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((r.astype(np.uint32) << 24) | (g.astype(np.uint32) << 16)
            | (b.astype(np.uint32) << 8) | np.uint32(255))


def _activity_colors(values: np.ndarray, lo_rgb: tuple, hi_rgb: tuple) -> np.ndarray:
    """values in [0, 1], shape (n, 8) -> RGBA u32 per value, from lo_rgb to hi_rgb."""
    v = np.clip(values, 0.0, 1.0).ravel()
    ch = [np.rint(lo + (hi - lo) * v) for lo, hi in zip(lo_rgb, hi_rgb, strict=True)]
    return _rgba_u32(*ch)


def replay_line(replay: RolloutResult, spec: TaskSpec) -> str:
    x, y, yaw = replay.start_pose
    if replay.failed:
        return (f"**replay**: numerically unstable at step {replay.steps}; scored "
                f"{replay.fitness:.1f}")
    end = "collided" if replay.collided else "no collision"
    return (f"**replay**: fitness {replay.fitness:.2f} in {replay.steps}/{spec.steps} steps, "
            f"{end}; start ({x:+.3f}, {y:+.3f}) m, {math.degrees(yaw):+.0f} deg")


def sampled_steps(n: int, every: int) -> np.ndarray:
    """Steps 0, every, 2 * every, ... of an n-point trace, and its last step."""
    steps = np.arange(0, n, max(1, int(every)))
    return steps if not n or steps[-1] == n - 1 else np.append(steps, n - 1)


def log_episode(rec: rr.RecordingStream, spec: TaskSpec, replay: RolloutResult, index: str,
                value: int, offset: int, every: int = 1) -> None:
    """One traced episode: its path (every step), start and collisions at (`index`=value,
    step=offset), and its poses, readings, motor signals and rewards at every `every`-th step
    from step `offset` on (columnar: a handful of send_columns calls, whatever the length)."""
    import rerun as rr

    tr = replay.trace
    if not tr or "pose" not in tr:  # a failed rollout carries no trace
        return
    pose = tr["pose"]
    n = len(pose)
    _set_index(rec, index, value, offset)
    rec.log("/arena/path", rr.LineStrips2D([pose[:, :2]], colors=[PATH], radii=[0.0025]))
    rec.log("/arena/start", rr.Points2D([pose[0, :2]], colors=[START], radii=[0.008],
                                        labels=["start"]))
    hits = collision_steps(spec, pose, replay.collided)
    rec.log("/arena/collisions", rr.Points2D(pose[hits, :2], colors=[COLLISION], radii=[0.012],
                                             labels=["collision"] * len(hits)))
    # the final pose on the `index` timeline alone (robot, lamps): where the replay ended
    rec.reset_time()
    rec.set_time(index, sequence=int(value))
    rec.log("/arena/robot", rr.Transform3D(translation=[pose[-1, 0], pose[-1, 1], 0.0],
                                           quaternion=_quat(pose[-1:, 2])[0]))
    lamps = tr.get("lamps")
    moving = lamps is not None and lamps.size and spec.layout.lamp_motion is not None
    if moving:
        rec.log("/arena/lamps", rr.Points2D(lamps[-1, :, :2], colors=[LAMP], radii=[0.015]))
    rec.reset_time()
    k = sampled_steps(n, every)  # trace rows kept
    steps = offset + k
    idx = [rr.TimeColumn("step", sequence=steps)]
    m = len(k)
    rec.send_columns("/arena/robot", indexes=idx, columns=rr.Transform3D.columns(
        translation=np.column_stack([pose[k, :2], np.zeros(m)]), quaternion=_quat(pose[k, 2])))
    if moving:
        n_l = lamps.shape[1]
        rec.send_columns("/arena/lamps", indexes=idx, columns=rr.Points2D.columns(
            positions=lamps[k, :, :2].reshape(-1, 2), colors=[LAMP] * (m * n_l),
            radii=np.full(m * n_l, 0.015)).partition([n_l] * m))
    prox = tr["proximity"][k]
    rec.send_columns("/behaviour/proximity", indexes=idx,
                     columns=rr.Scalars.columns(scalars=prox))
    rec.send_columns("/arena/robot/ir", indexes=idx, columns=rr.Points2D.columns(
        colors=_activity_colors(prox / 1023.0, (70, 70, 70), (255, 30, 30))).partition([8] * m))
    if spec.uses_light:
        light = tr["light"][k]
        rec.send_columns("/behaviour/light", indexes=idx,
                         columns=rr.Scalars.columns(scalars=light))
        rec.send_columns("/arena/robot/ls", indexes=idx, columns=rr.Points2D.columns(
            colors=_activity_colors((500.0 - light) / 450.0, (120, 100, 0), (255, 230, 0))
        ).partition([8] * m))
    # motor signals and rewards belong to steps 1..n-1 (the step they produced)
    k1 = k[k >= 1]
    if k1.size:
        s1 = offset + k1
        idx1 = [rr.TimeColumn("step", sequence=s1)]
        rec.send_columns("/behaviour/motors", indexes=idx1,
                         columns=rr.Scalars.columns(scalars=tr["motors"][k1 - 1]))
        rec.send_columns("/behaviour/reward", indexes=idx1,
                         columns=rr.Scalars.columns(scalars=tr["reward"][k1 - 1]))


def _quat(yaw: np.ndarray) -> np.ndarray:
    """Rotations about +z as Rerun's xyzw quaternions."""
    yaw = np.asarray(yaw, dtype=float)
    z = np.zeros_like(yaw)
    return np.column_stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)])


# -- layout ----------------------------------------------------------------------------------

def _plot(name: str, origin: str, contents: Any = "$origin/**", window: Any = None) -> Any:
    """A time-series view with its own x axis (Rerun links them all by default, which would
    squeeze the statistics into the behaviour plots' window)."""
    import rerun.blueprint as rrb

    if window is None:  # the whole timeline
        shown = rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(),
                              end=rrb.TimeRangeBoundary.infinite())
    else:
        shown = window.range
    return rrb.TimeSeriesView(name=name, origin=origin, contents=contents,
                              axis_x=rrb.TimeAxis(link="Independent", view_range=shown),
                              time_ranges=[window] if window is not None else None)


def default_blueprint(spec: TaskSpec, index: str = "generation") -> Any:
    """Arena, network and summary on top. For evolution (index `generation`, the timeline the
    viewer opens on) the statistics below, on the generation axis, with the replay's behaviour
    plots in a second tab (they need the `step` timeline); for a replay (index
    `start`) the behaviour below, on the step timeline it opens on."""
    import rerun.blueprint as rrb
    from rerun.blueprint import archetypes as rba

    pad = spec.layout.outer_half * 1.04
    # origin "/" so that the flip logged at /arena applies (a view's origin is its own frame)
    arena = rrb.Spatial2DView(name="arena", origin="/", contents=["/arena/**"],
                              visual_bounds=rrb.VisualBounds2D(x_range=[-pad, pad],
                                                               y_range=[-pad, pad]))
    g_pad = 1.38 * GRAPH_SCALE
    no_forces = {"force_link": rba.ForceLink(enabled=False),
                 "force_many_body": rba.ForceManyBody(enabled=False),
                 "force_position": rba.ForcePosition(enabled=False),
                 "force_collision_radius": rba.ForceCollisionRadius(enabled=False),
                 "force_center": rba.ForceCenter(enabled=False)}
    graph = rrb.GraphView(name="network (graph)", origin="/network/graph",
                          visual_bounds=rrb.VisualBounds2D(x_range=[-g_pad, g_pad],
                                                           y_range=[-g_pad, g_pad]), **no_forces)
    drawing = rrb.Spatial2DView(name="network (weights, biases)", origin="/network_drawing")
    window = rrb.VisibleTimeRange("step", start=rrb.TimeRangeBoundary.cursor_relative(
        seq=-spec.steps), end=rrb.TimeRangeBoundary.cursor_relative(seq=0))
    behaviour = [_plot("proximity (step)", "/behaviour/proximity", window=window)]
    if spec.uses_light:
        behaviour.append(_plot("light (step)", "/behaviour/light", window=window))
    behaviour.append(_plot("motors (step)", "/behaviour/motors", window=window))
    if index == "generation":
        side = rrb.TextDocumentView(name="summary", origin="/summary")
        evolution = rrb.Horizontal(
            _plot("fitness (generation)", "/evolution/fitness"),
            _plot("network size (generation)", "/evolution/size"),
            _plot("evaluations / s", "/evolution", ["/evolution/evals_per_s"]),
            _plot("population", "/evolution", ["/evolution/population"]),
            column_shares=[3, 3, 2, 2], name="evolution (timeline generation)")
        bottom = rrb.Tabs(evolution, rrb.Horizontal(*behaviour, name="replays (timeline step)"),
                          active_tab=0)
        timeline = "generation"
    else:
        side = rrb.Vertical(rrb.TextDocumentView(name="summary", origin="/summary"),
                            _plot("fitness per start", "/replay"), row_shares=[2, 1])
        bottom = rrb.Horizontal(*behaviour, _plot("reward (step)", "/behaviour/reward",
                                                  window=window))
        timeline = "step"
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(arena, graph, drawing, side, column_shares=[1, 1, 1, 1]),
                     bottom, row_shares=[3, 2]),
        # 25 steps/s: a 40 ms control period plays at the robot's own speed
        rrb.TimePanel(timeline=timeline, state="collapsed",
                      fps=1.0 / spec.robot.control_period),
        collapse_panels=True)
