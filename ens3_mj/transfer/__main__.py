"""Run an evolved genome on a Khepera over its serial line, and check the sim-to-real gap.

    python -m ens3_mj.transfer run genome=runs/light-seed0/best.json task=light \
        port=/dev/ttyUSB0 baud=38400 duration=60
    python -m ens3_mj.transfer check genome=runs/light-seed0/best.json task=light \
        port=virtual seed=3 duration=30

`run` drives the robot with the same sensor scaling, network and motor mapping as in
simulation and records sensors, motors and the odometry path to Rerun (out=FILE.rrd); the
robot is always sent D,0,0 at the end (normal end, Ctrl-C, timeout, serial error, exception).
`check` runs the genome in simulation and on the robot from matching starts and reports the
gap as JSON (and in Rerun): fitness ratio robot/sim (fitness computed the same way from the
robot's own readings and commands), path divergence (odometry against the simulated path),
collisions or saturated front sensors. `port=virtual` starts a virtual Khepera on a
pseudo-terminal at the simulation's start pose (see ens3_mj.transfer.virtual).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..config import TaskSpec, load_spec
from ..ens3.genome import Genome
from ..ens3.network import Network
from ..episode import fitness_weights, step_reward
from ..errors import UserError, run_cli
from ..evaluator import Rollout, network_inputs
from .loop import LoopResult, run_loop
from .protocol import KheperaClient
from .serial_robot import SerialRobot
from .virtual import number, parse_kv, twin_day, virtual_khepera

KEYS = {"genome", "task", "port", "baud", "duration", "max_speed", "out", "seed", "timeout",
        "time_scale", "robot", "day"}  # robot=measured [day=N]: port=virtual is a twin
MM_PER_PULSE = 1.0 / 12.0
AXLE_MM = 52.0
SATURATED = 1000  # a proximity reading this high means touching (the sensor saturates <= 10 mm)


class GenomeController:
    """The evolved network as a loop controller: readings in, integer wheel speeds out."""

    def __init__(self, genome: Genome, spec: TaskSpec, max_speed: float) -> None:
        self.spec = spec
        self.net = Network(genome)
        self.net.reset()
        self.max_speed = max_speed
        self.motors: list[np.ndarray] = []
        self.light: list[np.ndarray] = []

    def __call__(self, proximity: np.ndarray, light: np.ndarray) -> tuple[int, int]:
        if len(light) == 0:
            light = np.full(8, 500.0)
        m = np.clip(self.net.step(network_inputs(self.spec, proximity, light)), -1.0, 1.0).copy()
        self.motors.append(m)
        self.light.append(np.asarray(light, dtype=float))
        speeds = np.rint(m * self.max_speed)
        return int(speeds[0]), int(speeds[1])


def step_fitness(spec: TaskSpec, motors: np.ndarray, light: np.ndarray) -> np.ndarray:
    """Per-step fitness terms from motor signals (T, 2) and light readings (T, 8), as in sim."""
    return step_reward(spec.experiment == "light", fitness_weights(spec), motors, light)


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


def _load_genome(opts: dict[str, str]) -> Genome:
    if "genome" not in opts:
        raise UserError("genome=PATH is required (e.g. genome=runs/light-seed0/best.json)")
    path = Path(opts["genome"])
    if path.is_dir():
        path = path / "best.json"
    if not path.is_file():
        raise UserError(f"genome file {path} not found; give a genome JSON or a run directory")
    return Genome.load(path)


def _spec_for(genome: Genome, opts: dict[str, str]) -> TaskSpec:
    spec = load_spec(opts.get("task", "light"))
    if list(genome.inputs) != spec.input_labels:
        raise UserError(f"the genome's inputs {genome.inputs[:3]}... do not match task "
                        f"{spec.name}'s inputs {spec.input_labels[:3]}...; pick the task it "
                        "was evolved for")
    return spec


def drive(robot, genome: Genome, spec: TaskSpec, duration: float, max_speed: float,
          ) -> tuple[LoopResult, GenomeController]:
    """Run the genome on `robot` for `duration` s at the task's control period."""
    controller = GenomeController(genome, spec, max_speed)
    robot.set_odometry(0, 0)
    result = run_loop(robot, controller, spec.robot.control_period, duration_s=duration,
                      read_light=spec.uses_light, max_speed=int(math.ceil(max_speed)),
                      read_odometry=True)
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


def _summary(spec: TaskSpec, result: LoopResult, controller: GenomeController) -> dict[str, Any]:
    prox = np.array([r.proximity for r in result.records]).reshape(-1, 8)
    motors = np.array(controller.motors).reshape(-1, 2)
    light = np.array(controller.light).reshape(-1, 8)
    fitness, saturated = readings_fitness(spec, step_fitness(spec, motors, light), prox)
    return {"steps": result.steps, "fitness": fitness,
            "saturated_front_steps": saturated, "overruns": result.overruns,
            "max_busy_s": round(result.max_busy_s, 4)}


def _open_robot(opts: dict[str, str], spec: TaskSpec, seed: int, stack):
    port = opts.get("port")
    if not port:
        raise UserError("port=DEVICE is required (e.g. port=/dev/ttyUSB0, or port=virtual)")
    baud = int(number(opts, "baud", 38400, int))
    virtual = None
    if port != "virtual" and "robot" in opts:
        raise UserError("robot=measured (a virtual twin) needs port=virtual")
    if port == "virtual":
        path, sim, emu = stack.enter_context(virtual_khepera(
            spec.name, seed=seed, baud=baud, time_scale=number(opts, "time_scale", 1.0),
            twin_day=twin_day(opts)))
        port, virtual = path, sim
    client = stack.enter_context(KheperaClient(port, baud=baud,
                                               timeout=number(opts, "timeout", 0.3)))
    return SerialRobot(client), virtual


def _record(out: str | None, spec: TaskSpec, name: str, result: LoopResult,
            controller: GenomeController, path: np.ndarray, sim_path: np.ndarray | None) -> None:
    if not out:
        return
    import rerun as rr

    rec = rr.RecordingStream("ens3-mj-transfer", recording_id=name)
    rec.save(out)
    steps = np.arange(result.steps)
    prox = np.array([r.proximity for r in result.records], dtype=float).reshape(-1, 8)
    motors = np.array(controller.motors).reshape(-1, 2)
    idx = [rr.TimeColumn("step", sequence=steps)]
    rec.send_columns("robot/proximity", indexes=idx, columns=rr.Scalars.columns(scalars=prox))
    rec.send_columns("robot/motors", indexes=idx, columns=rr.Scalars.columns(scalars=motors))
    if spec.uses_light:
        light = np.array(controller.light).reshape(-1, 8)
        rec.send_columns("robot/light", indexes=idx, columns=rr.Scalars.columns(scalars=light))
    rec.log("arena/odometry_path", rr.LineStrips2D([path[:, :2]], colors=[(220, 60, 60)]),
            static=True)
    if sim_path is not None:
        rec.log("arena/sim_path", rr.LineStrips2D([sim_path[:, :2]], colors=[(60, 60, 220)]),
                static=True)
    rec.flush()
    rec.disconnect()


def cmd_run(opts: dict[str, str]) -> int:
    import contextlib

    genome = _load_genome(opts)
    spec = _spec_for(genome, opts)
    duration = number(opts, "duration", 60.0)
    max_speed = number(opts, "max_speed", spec.robot.max_speed)
    with contextlib.ExitStack() as stack:
        robot, _ = _open_robot(opts, spec, int(number(opts, "seed", 0, int)), stack)
        result, controller = drive(robot, genome, spec, duration, max_speed)
    odo = np.array([r.odometry for r in result.records], dtype=float).reshape(-1, 2)
    path = dead_reckoning((0.0, 0.0, 0.0), odo) if len(odo) else np.zeros((1, 3))
    _record(opts.get("out"), spec, "run", result, controller, path, None)
    print(json.dumps(_summary(spec, result, controller)))
    return 0


def cmd_check(opts: dict[str, str]) -> dict[str, Any]:
    import contextlib

    genome = _load_genome(opts)
    spec = _spec_for(genome, opts)
    seed = int(number(opts, "seed", 0, int))
    duration = number(opts, "duration", 30.0)
    max_speed = number(opts, "max_speed", spec.robot.max_speed)
    steps = int(round(duration / spec.robot.control_period))
    sim_spec = dataclasses.replace(spec, steps=steps)
    sim = Rollout(sim_spec).run(genome, seed, trace=True)
    with contextlib.ExitStack() as stack:
        robot, virtual = _open_robot(opts, spec, seed, stack)
        result, controller = drive(robot, genome, spec, duration, max_speed)
    summary = _summary(sim_spec, result, controller)
    odo = np.array([r.odometry for r in result.records], dtype=float).reshape(-1, 2)
    path = dead_reckoning(sim.start_pose, odo)
    n = min(len(path), len(sim.trace["pose"]))
    gap = np.linalg.norm(path[:n, :2] - sim.trace["pose"][:n, :2], axis=1)
    # the simulation scored as the robot is: from its readings, ended at the first saturation
    sim_fit, sim_sat = readings_fitness(sim_spec, np.asarray(sim.trace["reward"]),
                                        np.asarray(sim.trace["proximity"])[:sim.steps])
    report: dict[str, Any] = {
        "task": spec.name, "seed": seed, "duration_s": duration, "steps": steps,
        "sim": {"fitness": sim_fit, "fitness_contact_rule": sim.fitness, "steps": sim.steps,
                "collided": sim.collided, "saturated_front_steps": sim_sat},
        "robot": summary,
        "fitness_ratio": summary["fitness"] / sim_fit if sim_fit else math.nan,
        "path_divergence_m": {"mean": float(gap.mean()), "final": float(gap[-1])},
        "link": {"port": opts.get("port"), "baud": int(number(opts, "baud", 38400, int))},
    }
    if virtual is not None:
        true = np.array(virtual.path)
        m = min(len(true), len(path))
        report["virtual"] = {"collisions": virtual.collisions,
                             "odometry_error_m": float(np.linalg.norm(
                                 true[m - 1, :2] - path[m - 1, :2]))}
    _record(opts.get("out"), spec, "check", result, controller, path, sim.trace["pose"])
    return report


def main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__)
        return 0
    command, rest = argv[0], argv[1:]
    opts = parse_kv(rest, KEYS, "e.g. genome=best.json task=light port=/dev/ttyUSB0")
    if command == "run":
        return cmd_run(opts)
    if command == "check":
        print(json.dumps(cmd_check(opts), indent=2))
        return 0
    raise UserError(f"unknown command {command!r}; use run or check")


if __name__ == "__main__":
    run_cli(main)
