"""The sim-to-real check as a library: `check(genome, task, port=...) -> CheckResult`.

The genome runs in simulation and then on a robot (a real Khepera on a serial port, or
`port="virtual"`: a virtual Khepera on a pseudo-terminal at the simulation's start pose) from
matching starts, and the result says how far the two are apart: fitness ratio robot/sim (both
scored from the readings, as a robot without a contact sensor must be), path divergence
(odometry against the simulated path), saturated front sensors, and a verdict.
`python -m ens3_mj.transfer check` is this function behind the key=value parser; reproduce,
study, compare and analysis call it directly. Every key is checked before the robot moves.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..cli import Key, help_table
from ..config import TaskSpec
from ..ens3.genome import Genome
from ..ens3.network import Network
from ..episode import (
    ObstacleFitness,
    fitness_weights,
    obstacle_reward,
    ring_series,
    step_reward,
    window_mean,
)
from ..errors import UserError
from ..evaluation import Rollout
from ..policy import Controller, load_genome, spec_for
from ..robot import PULSES_PER_M, dimensions
from .cli import Session
from .loop import LoopResult, StepRecord, check_link, run_loop, stopping
from .protocol import MAX_SPEED, SUPPORTED_BAUDS, KheperaClient
from .serial_robot import NonFiniteOutput, SerialRobot
from .virtual import DEFAULT_TWIN_DAY, twin_day, virtual_khepera

MAX_DURATION_S = 3600.0  # one battery; also the virtual Khepera's simulated horizon
# every key of run and check, declared once: parsing, the one-line errors and --help
KEY_LIST: tuple[Key, ...] = (
    Key("genome", help="genome JSON file, or a run folder (its best.json is used)",
        shown="required"),
    Key("task", default="light", help="task the genome was evolved for (tasks/NAME.yaml): "
        "inputs, period, fitness"),
    Key("port", help="serial device (/dev/ttyUSB0), a pyserial URL (spy://...), or 'virtual' "
        "for a simulated Khepera on a pty", shown="required"),
    Key("baud", int, 38400, "baud rate of the robot's mode switch: 9600, 19200, 38400, 57600, "
        "115200", lo=1, hi=10**7),
    Key("duration", float, None, "seconds to drive: finite, at least one control period, at "
        "most 3600", lo=0.0, hi=MAX_DURATION_S, lo_open=True, shown="run 60, check 30",
        example="30"),
    Key("max_speed", float, None, "wheel speed for a network output of 1, in pulses/10 ms "
        "(0 < v <= 127)", lo=0.0, hi=MAX_SPEED, lo_open=True,
        shown="the task's robot.max_speed", example="10"),
    Key("timeout", float, 0.3, "seconds to wait for each reply; 4 attempts before a robot "
        "timeout (0 < t <= 10)", lo=0.0, hi=10.0, lo_open=True),
    Key("seed", int, 0, "start pose of the simulation (check) and of port=virtual "
        "(0..2**31-1)", lo=0, hi=2**31 - 1),
    Key("time_scale", float, 1.0, "port=virtual only: simulated seconds per real second "
        "(0 < s <= 10)", lo=0.0, hi=10.0, lo_open=True),
    Key("out", help="write a Rerun recording FILE.rrd (sensors, motors, paths) at the end"),
    Key("format", default="text", help="text (for people) or json (for scripts, on stdout)",
        choices=("text", "json")),
    Key("progress", default="auto", help="a progress line on stderr every 5 s: auto (when "
        "stderr is a terminal), true, false", choices=("auto", "true", "false")),
    Key("robot", default="model", help="port=virtual only: model (the task's IR model) or "
        "measured (a twin of the measured Khepera II, docs/transfer.md)",
        choices=("model", "measured")),
    Key("day", int, DEFAULT_TWIN_DAY, "robot=measured only: the calibration day of the twin "
        "(3, 30, 31)"),
    Key("min_ratio", float, 0.9, "check only: the verdict 'transfers' needs fitness ratio "
        "robot/sim >= this", lo=0.0, hi=10.0),
)
KEY_BY_NAME = {k.name: k for k in KEY_LIST}
# key -> (default, one line); `--help` prints these, a test checks every key has one
HELP: dict[str, tuple[str, str]] = help_table(KEY_LIST)
KEYS = set(HELP)
ONLY_CHECK = {"min_ratio"}
VIRTUAL_ONLY = {"run": {"seed", "time_scale", "robot", "day"},
                "check": {"time_scale", "robot", "day"}}
STOP_DEADLINE_S = 2.0  # how long the final D,0,0 is resent on silence or noise
MM_PER_PULSE = 1000.0 / PULSES_PER_M
AXLE_MM = dimensions().axle * 1000.0  # the compiled model's wheel separation
SATURATED = 1000  # a proximity reading this high means touching (the sensor saturates <= 10 mm)


class GenomeController:
    """The evolved network as a loop controller: readings in, integer wheel speeds out."""

    def __init__(self, genome: Genome, spec: TaskSpec, max_speed: float) -> None:
        self.policy = Controller(genome, spec)
        self.max_speed = max_speed
        self.motors: list[np.ndarray] = []
        self.light: list[np.ndarray] = []

    def __call__(self, proximity: np.ndarray, light: np.ndarray) -> tuple[int, int]:
        if len(light) == 0:
            light = np.full(8, 500.0)
        with np.errstate(all="ignore"):  # a NaN is reported below, not as a numpy warning
            raw = self.policy.act({"proximity": proximity, "light": light})
        if not np.all(np.isfinite(raw)):
            raise NonFiniteOutput(f"the genome's network output {raw.tolist()} is not finite "
                                  f"at step {len(self.motors)}")
        m = np.clip(raw, -1.0, 1.0).copy()
        self.motors.append(m)
        self.light.append(np.asarray(light, dtype=float))
        speeds = np.rint(m * self.max_speed)
        return int(speeds[0]), int(speeds[1])


def step_fitness(spec: TaskSpec, motors: np.ndarray, light: np.ndarray,
                 proximity: np.ndarray | None = None) -> np.ndarray:
    """Per-step fitness terms from motor signals (T, 2), light readings (T, 8) and, for the
    obstacle variants, the proximity readings (T, 8) of each step, as in sim."""
    f = ObstacleFitness.of(spec)
    if spec.experiment == "light" or not f.windowed:
        return step_reward(spec.experiment == "light", fitness_weights(spec), motors, light)
    ring, n = ring_series(motors, f.window)
    return obstacle_reward(f, motors, window_mean(ring, n), proximity)


def dead_reckoning(start: tuple[float, float, float], odometry: np.ndarray) -> np.ndarray:
    """Path (T, 3) integrated from wheel counters (T, 2) in pulses, from a known start pose."""
    x, y, yaw = start
    out = [(x, y, yaw)]
    d = np.diff(odometry, axis=0) * MM_PER_PULSE / 1000.0
    for dl, dr in d:
        ds, dth = (dl + dr) / 2, (dr - dl) / (AXLE_MM / 1000.0)
        x += ds * math.cos(yaw + dth / 2)
        y += ds * math.sin(yaw + dth / 2)
        yaw += dth
        out.append((x, y, yaw))
    return np.array(out)


# -- input --------------------------------------------------------------------------------------

@dataclasses.dataclass
class Options:
    """Every key of a run or check, checked before the robot (or the simulation) starts."""

    command: str
    genome: Genome
    spec: TaskSpec
    port: str
    baud: int
    duration: float
    max_speed: float
    timeout: float
    seed: int
    time_scale: float
    out: Path | None
    format: str
    progress: bool
    min_ratio: float
    twin_day: int | None = None  # robot=measured day=N: port=virtual is a twin of that day

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.spec.robot.control_period))


def check_outputs(genome: Genome, spec: TaskSpec, steps: int = 50) -> None:
    """Refuse, before the robot moves, a genome whose network gives NaN/inf on plain inputs
    (finite but huge weights): a robot cannot be driven by it."""
    net = Network(genome)
    n = len(spec.input_labels)
    rng = np.random.default_rng(0)
    for x in (np.zeros(n), np.full(n, 0.5), np.ones(n), None):
        net.reset()
        for _ in range(steps):
            with np.errstate(all="ignore"):
                out = net.step(rng.uniform(0.0, 1.0, n) if x is None else x)
            if not np.all(np.isfinite(out)):
                raise UserError(f"the genome's network outputs {out.tolist()} on test inputs "
                                "(weights or biases too large); it cannot drive a robot, pick "
                                "another genome")


def parse_options(command: str, values: Mapping[str, Any],
                  given: Collection[str] | None = None) -> Options:
    """Check every key (cheap ones first, then the genome): any problem is one UserError.

    `values`: typed values by key (missing ones take their defaults; `genome` may be a Genome
    and `task` a TaskSpec); `given`: the keys the caller set (default: those in `values`),
    for the keys that only apply to check or to port=virtual."""
    given = set(values if given is None else given)
    v = {k.name: k.default for k in KEY_LIST}
    v.update(values)
    for name, key in KEY_BY_NAME.items():
        if name not in ("genome", "task"):
            key.check(v[name])
    if command != "check":
        for key in sorted(ONLY_CHECK & given):
            raise UserError(f"{key} only applies to transfer check; drop it")
    port = v["port"] or ""
    if not port:
        raise UserError("port=DEVICE is required (e.g. port=/dev/ttyUSB0, or port=virtual)")
    if port != "virtual":
        for key in sorted(VIRTUAL_ONLY[command] & given):
            raise UserError(f"{key} only applies to port=virtual (a simulated Khepera); drop "
                            "it for a real robot")
    baud = int(v["baud"])
    if baud not in SUPPORTED_BAUDS:
        raise UserError(f"baud={baud} is not a Khepera baud rate; use one of "
                        f"{', '.join(map(str, SUPPORTED_BAUDS))}")
    duration = float(v["duration"] if v["duration"] is not None
                     else 60.0 if command == "run" else 30.0)
    out = None
    if v["out"]:
        out = Path(v["out"])
        if out.suffix != ".rrd":
            raise UserError(f"out={out} must end in .rrd (a Rerun recording)")
        if out.is_dir() or not out.parent.is_dir():
            raise UserError(f"out={out}: {out.parent} must be an existing folder and {out.name} "
                            "not a folder; create the folder first")
        if not os.access(out.parent, os.W_OK):
            raise UserError(f"out={out}: the folder {out.parent} is not writable")
    genome = load_genome(v["genome"])
    spec = spec_for(genome, v["task"])
    period = spec.robot.control_period
    if duration < period - 1e-9:
        raise UserError(f"duration={duration:g} s is shorter than one control period "
                        f"({period:g} s); give e.g. duration=30")
    max_speed = float(spec.robot.max_speed if v["max_speed"] is None else v["max_speed"])
    check_link(period, baud, spec.uses_light, read_odometry=True)  # run_loop checks it too
    check_outputs(genome, spec)
    show = {"true": True, "false": False}.get(v["progress"])
    if show is None:
        show = bool(getattr(sys.stderr, "isatty", lambda: False)())
    twin = twin_day({k: v[k] for k in ("robot", "day") if k in given})
    return Options(command, genome, spec, port, baud, duration, max_speed, float(v["timeout"]),
                   int(v["seed"]), float(v["time_scale"]), out, v["format"], show,
                   float(v["min_ratio"]), twin)


# -- driving ---------------------------------------------------------------------------------

def drive(robot, genome: Genome, spec: TaskSpec, duration: float, max_speed: float,
          on_step=None, steps: int | None = None) -> tuple[LoopResult, GenomeController]:
    """Run the genome on `robot` for `duration` s at the task's control period (or for
    exactly `steps` steps, however long overruns make them: the check compares step counts)."""
    controller = GenomeController(genome, spec, max_speed)
    with stopping(robot):
        robot.set_odometry(0, 0)
    result = run_loop(robot, controller, spec.robot.control_period,
                      duration_s=None if steps is not None else duration, steps=steps,
                      read_light=spec.uses_light, max_speed=int(math.ceil(max_speed)),
                      read_odometry=True, on_step=on_step)
    return result, controller


def readings_fitness(spec: TaskSpec, terms: np.ndarray, proximity: np.ndarray
                     ) -> tuple[float, int]:
    """Fitness as a robot without a contact sensor can score it: the per-step `terms`, ended
    (for obstacle F1) at the first step whose front readings (T, 8) saturate; and how many
    steps saturate. The check scores the simulation with the same rule, so the ratio compares
    like with like (a wall follower can saturate a sensor without touching)."""
    saturated = np.flatnonzero((proximity[:, :6] >= SATURATED).any(axis=1))
    if spec.experiment == "obstacle" and spec.terminate_on_collision and len(saturated):
        terms = terms[: saturated[0] + 1]
    return float(np.sum(terms)), int(len(saturated))


def robot_summary(spec: TaskSpec, result: LoopResult, controller: GenomeController) -> RobotSide:
    prox = np.array([r.proximity for r in result.records]).reshape(-1, 8)
    motors = np.array(controller.motors).reshape(-1, 2)
    light = np.array(controller.light).reshape(-1, 8)
    n = len(motors)
    fitness, saturated = readings_fitness(spec, step_fitness(spec, motors, light, prox[:n]),
                                          prox)
    return RobotSide(result.steps, fitness, saturated, result.overruns,
                     round(result.max_busy_s, 4))


@contextlib.contextmanager
def open_robot(o: Options, session: Session):
    """The SerialRobot on `o.port` (for port=virtual, a virtual Khepera started here first)."""
    with contextlib.ExitStack() as stack:
        virtual = None
        port = o.port
        if port == "virtual":
            path, sim, _ = stack.enter_context(virtual_khepera(
                o.spec, seed=o.seed, baud=o.baud, time_scale=o.time_scale,
                twin_day=o.twin_day))
            port, virtual = path, sim
        client = stack.enter_context(KheperaClient(port, baud=o.baud, timeout=o.timeout))
        session.port = port
        session.robot = SerialRobot(client, stop_deadline_s=STOP_DEADLINE_S)
        yield session.robot, virtual


def record(out: Path | None, spec: TaskSpec, name: str, result: LoopResult,
            controller: GenomeController, path: np.ndarray, sim_path: np.ndarray | None) -> None:
    """Write the recording to a temporary name and move it in place: never half a file."""
    if out is None:
        return
    import rerun as rr

    part = out.with_name(f".{out.name}.{os.getpid()}.part")
    from ..recording import TRANSFER_APP_ID
    from ..recording import entities as E

    rec = rr.RecordingStream(TRANSFER_APP_ID, recording_id=name)
    rec.save(str(part))
    try:
        steps = np.arange(result.steps)
        prox = np.array([r.proximity for r in result.records], dtype=float).reshape(-1, 8)
        motors = np.array(controller.motors).reshape(-1, 2)
        idx = [rr.TimeColumn(E.STEP, sequence=steps)]
        rec.send_columns(E.TRANSFER_PROXIMITY, indexes=idx,
                         columns=rr.Scalars.columns(scalars=prox))
        rec.send_columns(E.TRANSFER_MOTORS, indexes=idx,
                         columns=rr.Scalars.columns(scalars=motors))
        if spec.uses_light:
            light = np.array(controller.light).reshape(-1, 8)
            rec.send_columns(E.TRANSFER_LIGHT, indexes=idx,
                             columns=rr.Scalars.columns(scalars=light))
        rec.log(E.TRANSFER_ODOMETRY_PATH, rr.LineStrips2D([path[:, :2]], colors=[(220, 60, 60)]),
                static=True)
        if sim_path is not None:
            rec.log(E.TRANSFER_SIM_PATH, rr.LineStrips2D([sim_path[:, :2]],
                                                      colors=[(60, 60, 220)]), static=True)
        rec.flush()
        rec.disconnect()
        os.replace(part, out)
    finally:
        with contextlib.suppress(FileNotFoundError):
            part.unlink()


def json_safe(x: Any) -> Any:
    """NaN/inf become null: strict JSON for scripts."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def verdict(report: dict[str, Any], min_ratio: float) -> tuple[bool, str]:
    """Does the genome transfer? The fitness ratio decides; path divergence is shown beside."""
    ratio, div = report["fitness_ratio"], report["path_divergence_m"]["mean"] * 1000
    if not math.isfinite(ratio) or report["sim"]["fitness"] <= 0:
        return False, (f"does not transfer (the simulated fitness is {report['sim']['fitness']:g}"
                       f", so the fitness ratio says nothing; path divergence {div:.0f} mm)")
    ok = ratio >= min_ratio
    return ok, (f"{'transfers' if ok else 'does not transfer'} (fitness ratio {ratio:.2f} "
                f"{'>=' if ok else '<'} {min_ratio:g}, path divergence {div:.0f} mm)")


# -- the result --------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class SimSide:
    """The simulated run, scored as the robot is (from its readings, ended at the first
    saturated front reading) and by the contact rule evolution used."""

    fitness: float
    fitness_contact_rule: float
    steps: int
    collided: bool
    saturated_front_steps: int


@dataclasses.dataclass(frozen=True)
class RobotSide:
    """The run on the robot: fitness from its own readings and commands, timing."""

    steps: int
    fitness: float
    saturated_front_steps: int
    overruns: int
    max_busy_s: float


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """What `check` measured; `to_dict()` is the JSON of `transfer check format=json`."""

    task: str
    seed: int
    duration_s: float
    steps: int
    sim: SimSide
    robot: RobotSide
    fitness_ratio: float  # robot / sim fitness; NaN when the simulation scored 0
    path_divergence_mean_m: float
    path_divergence_final_m: float
    port: str
    baud: int
    transfers: bool
    min_ratio: float
    verdict: str
    virtual_collisions: int | None = None  # port=virtual: collision steps of the virtual robot
    odometry_error_m: float | None = None  # port=virtual: odometry against its true path

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "task": self.task, "seed": self.seed, "duration_s": self.duration_s,
            "steps": self.steps, "sim": dataclasses.asdict(self.sim),
            "robot": dataclasses.asdict(self.robot), "fitness_ratio": self.fitness_ratio,
            "path_divergence_m": {"mean": self.path_divergence_mean_m,
                                  "final": self.path_divergence_final_m},
            "link": {"port": self.port, "baud": self.baud}}
        if self.virtual_collisions is not None:
            d["virtual"] = {"collisions": self.virtual_collisions,
                            "odometry_error_m": self.odometry_error_m}
        d["verdict"] = {"transfers": self.transfers, "min_ratio": self.min_ratio,
                        "text": self.verdict}
        return d


def check(genome: Genome | str | Path, task: str | TaskSpec = "light", *,
          port: str = "virtual", seed: int = 0, duration: float = 30.0, baud: int = 38400,
          max_speed: float | None = None, timeout: float | None = None,
          time_scale: float | None = None, robot: str | None = None, day: int | None = None,
          min_ratio: float = 0.9, out: str | Path | None = None,
          session: Session | None = None) -> CheckResult:
    """Run `genome` (a Genome, a genome file or a run folder) in simulation and then on the
    robot at `port` from the start of `seed`, for `duration` s; every value is checked as
    the command line checks it (a UserError before anything moves). `robot`/`day`/
    `time_scale` apply to port="virtual" only (robot="measured": the twin of the measured
    Khepera II)."""
    given = {"genome": genome, "task": task, "port": port, "seed": seed, "duration": duration,
             "baud": baud, "max_speed": max_speed, "timeout": timeout,
             "time_scale": time_scale, "robot": robot, "day": day, "min_ratio": min_ratio,
             "out": None if out is None else str(out), "progress": "false"}
    o = parse_options("check", {k: v for k, v in given.items() if v is not None})
    return run_check(o, session)


def run_check(o: Options, session: Session | None = None,
              on_step: Callable[[StepRecord], None] | None = None,
              note: Callable[[str], None] | None = None) -> CheckResult:
    """The check of checked options `o`; `on_step` sees every robot step and `note` gets the
    progress lines (the command line prints them)."""
    session = Session() if session is None else session
    spec, genome, seed, duration, steps = o.spec, o.genome, o.seed, o.duration, o.steps
    sim_spec = dataclasses.replace(spec, steps=steps)
    session.phase = "simulating"
    if note:
        note(f"transfer check: simulation, {duration:g} s ({steps} steps) from seed {seed}")
    sim = Rollout(sim_spec).run(genome, seed, trace=True)
    motors = np.asarray(sim.trace.get("motors", np.zeros((0, 2))), dtype=float)
    if getattr(sim, "failed", False) or not np.all(np.isfinite(motors)):
        raise NonFiniteOutput("the genome's rollout failed in simulation (non-finite outputs or "
                              "an unstable simulation)")
    if note:
        note(f"transfer check: simulation done (fitness {sim.fitness:.4g}); now the robot on "
             f"{o.port}, {duration:g} s")
    with open_robot(o, session) as (robot, virtual):
        session.phase, session.duration_s, session.steps = "driving", duration, steps
        result, controller = drive(robot, genome, spec, duration, o.max_speed, on_step,
                                   steps=steps)
    session.phase = "finishing"
    rob = robot_summary(sim_spec, result, controller)
    odo = np.array([r.odometry for r in result.records], dtype=float).reshape(-1, 2)
    path = dead_reckoning(sim.start_pose, odo)
    n = min(len(path), len(sim.trace["pose"]))
    gap = np.linalg.norm(path[:n, :2] - sim.trace["pose"][:n, :2], axis=1)
    # the simulation scored as the robot is: from its readings, ended at the first saturation
    sim_fit, sim_sat = readings_fitness(sim_spec, np.asarray(sim.trace["reward"]),
                                        np.asarray(sim.trace["proximity"])[:sim.steps])
    ratio = rob.fitness / sim_fit if sim_fit else math.nan
    collisions = odo_error = None
    if virtual is not None:
        true = np.array(virtual.path)
        m = min(len(true), len(path))
        collisions = virtual.collisions
        odo_error = float(np.linalg.norm(true[m - 1, :2] - path[m - 1, :2]))
    ok, text = verdict({"fitness_ratio": ratio, "sim": {"fitness": sim_fit},
                        "path_divergence_m": {"mean": float(gap.mean())}}, o.min_ratio)
    record(o.out, spec, "check", result, controller, path, sim.trace["pose"])
    return CheckResult(
        task=spec.name, seed=seed, duration_s=duration, steps=steps,
        sim=SimSide(sim_fit, sim.fitness, sim.steps, sim.collided, sim_sat), robot=rob,
        fitness_ratio=ratio, path_divergence_mean_m=float(gap.mean()),
        path_divergence_final_m=float(gap[-1]), port=o.port, baud=o.baud, transfers=ok,
        min_ratio=o.min_ratio, verdict=text, virtual_collisions=collisions,
        odometry_error_m=odo_error)
