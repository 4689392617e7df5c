"""One episode of an experiment, on a raw MjModel/MjData: reset, act, sense, score.

Both the dm_control task (`ens3_mj.tasks`) and the fast evaluator (`ens3_mj.evaluation`) drive
the simulation through this class, in the same order of calls, so a genome scores the same in
either (a test checks it step by step). The order within a control step is:

  act(action)   -> motor signals clipped to [-1, 1], wheel speeds set, lamps moved
  n x mj_step   -> physics (n = control_period / physics_timestep)
  sense()       -> kinematics refreshed, sensors read (with this step's noise), collision
                   checked, the step's fitness term computed

Randomness: an episode seed gives, through numpy SeedSequence, independent streams for the
start pose, the proximity noise and the light noise, drawn up front for the whole episode, so
skipping light sensing (obstacle task) leaves every other number unchanged. Motion noise has its
own stream (`MOTOR_STREAM`), so turning it on or off changes no other draw.

The robot's world (issue 11): motion noise scales the two commanded wheel speeds every control
step (`motor_commands`, the paper's simulator's magnitudes); with `robot.latency_steps` = L the
network acts on readings L control periods old (`observed_proximity` / `observed_light`; the
fitness and the trace use the current readings); the robot starts at its computed rest height
(`rest_height`), so it does not drop onto the floor.

Readings go through the batch functions of `ens3_mj.sensors` (here with a batch of one), the
very code the lockstep evaluator runs over many robots, so both give the same numbers.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from .arenas import sample_start_pose
from .config import TaskSpec
from .robot import PULSES_PER_M, SPEED_PERIOD
from .sensors import (
    LIGHT_DARK,
    PROX_MAX,
    DataViews,
    IrModel,
    IrParams,
    NoiseLevels,
    SensorSuite,
    light_noise,
    make_ir_model,
)

ROBOT = "khepera/"
#: spawn key of the motion-noise stream: a child of the episode seed that no other stream uses
MOTOR_STREAM = 101
#: how long (s) the robot is let settle on its wheels and supports to find its rest height
SETTLE_SECONDS = 2.0


def motor_commands(speed: np.ndarray, noise: np.ndarray | None, level: float) -> np.ndarray:
    """Wheel commands (..., 2) actually carried out, from the commanded speeds (..., 2).

    The paper's simulator (reference khepera.md 5.1) scales each wheel's travel by U(1 - a,
    1 + a) and the rotation by U(1 - a/2, 1 + a/2) every step (a = 0.1 there); here the same
    factors act on the wheel speeds before the physics: with per-wheel gains gL, gR and rotation
    gain gw (from the uniform [-1, 1) draws `noise` (..., 3)), the mean speed is
    (gL vL + gR vR) / 2 and the half-difference gw (gR vR - gL vL) / 2. Elementwise, so one
    robot and a batch give the same numbers. `noise` None: the commands unchanged.
    """
    if noise is None:
        return speed
    gl = 1.0 + level * noise[..., 0]
    gr = 1.0 + level * noise[..., 1]
    gw = 1.0 + 0.5 * level * noise[..., 2]
    vl = gl * speed[..., 0]
    vr = gr * speed[..., 1]
    mean = (vl + vr) * 0.5
    half = gw * ((vr - vl) * 0.5)
    return np.stack((mean - half, mean + half), axis=-1)
#: SeedSequence spawn key of the per-episode IR sensor draws (gains and floors): a child of
#: the episode seed of its own, so adding it left the start pose and noise streams unchanged.
IR_STREAM = 11


#: The obstacle task's fitness variants: the paper's F1 and two for the search study
#: (docs/fitness.md): a straightness term as F2's, and Floreano and Mondada's (1994) Khepera
#: fitness. Their turning term reads a moving average of the motor signals over `window`
#: control steps, not one step: per step, a wheel that flips between +1 and -1 each control
#: step scores full marks while the robot pivots in place (measured, issue 23).


@dataclass(frozen=True)
class ObstacleFitness:
    """The obstacle task's per-step fitness: `variant` (OBSTACLE_FITNESS), `beta` (the
    straightness weight) and `window` (control steps of the turning term's average)."""

    variant: str = "f1"
    beta: float = 1.0
    window: int = 10

    @classmethod
    def of(cls, spec: TaskSpec) -> ObstacleFitness:
        f = spec.fitness
        return cls(str(f.get("variant", "f1")), float(f.get("beta", 1.0)),
                   int(f.get("window", 10)))

    @property
    def windowed(self) -> bool:
        """Whether the reward reads the moving average (every variant but the paper's F1)."""
        return self.variant != "f1"


def window_mean(ring: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The mean of the last n motor signals from rings (..., W, 2) that hold step s's signals
    at index (s - 1) % W (zeros where none yet): summed in index order, one elementwise add at
    a time, so one robot and a batch give the same bits."""
    acc = ring[..., 0, :]
    for k in range(1, ring.shape[-2]):
        acc = acc + ring[..., k, :]
    return acc / np.asarray(n, dtype=float)[..., None]


def ring_series(motors: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """The rings (T, W, 2) and counts (T,) that stepping an episode builds, from its motor
    signals (T, 2): for a whole trace (the transfer check scores the robot with it)."""
    motors = np.asarray(motors, dtype=float).reshape(-1, 2)
    u = np.arange(len(motors))
    ring = np.zeros((len(motors), window, 2))
    for k in range(window):
        src = u - ((u - k) % window)
        ok = src >= 0
        ring[ok, k] = motors[src[ok]]
    return ring, np.minimum(u + 1, window)


def obstacle_reward(f: ObstacleFitness, motors: np.ndarray, mean: np.ndarray | None,
                    proximity: np.ndarray | None) -> np.ndarray:
    """The obstacle task's per-step term, vectorised over leading axes: F1's M0 + M1; with
    `straight`, + beta * (1 - dM) where dM = |mean0 - mean1| / 2 in [0, 1]; with `fm`,
    (M0 + M1) * (1 - sqrt(dM)) * (1 - i), i the highest proximity reading / PROX_MAX at the
    start of the step (the newest the robot has when it acts, as on the real Khepera)."""
    motors = np.asarray(motors, dtype=float)
    f1 = motors[..., 0] + motors[..., 1]
    if f.variant == "f1":
        return f1
    dm = np.abs(mean[..., 0] - mean[..., 1]) * 0.5
    if f.variant == "straight":
        return f1 + f.beta * (1.0 - dm)
    i = np.minimum(np.asarray(proximity, dtype=float).max(axis=-1) / PROX_MAX, 1.0)
    return f1 * (1.0 - np.sqrt(dm)) * (1.0 - i)


def fitness_weights(spec: TaskSpec) -> tuple[float, ...]:
    """(alpha, beta, gamma, forward_only) of a task's F2, as `step_reward` takes them."""
    f = spec.fitness
    return (*(float(f.get(k, 0.0)) for k in ("alpha", "beta", "gamma")),
            float(bool(f.get("forward_only", 0.0))))


def step_reward(light_task: bool, weights: tuple[float, ...], motors: np.ndarray,
                light: np.ndarray) -> np.ndarray:
    """The per-step fitness term: F1's M0 + M1, or F2's alpha*M + beta*(1 - dM) + gamma*(1 - P_ls).

    M = |M0| + |M1| pays driving backwards as much as forwards; with a fourth weight
    `forward_only` (fitness.forward_only: true) M = max(M0, 0) + max(M1, 0) counts forward
    motion only. Vectorised over leading axes (motors (..., 2), light (..., 8)), so the
    composer task, the batched evaluator and the transfer check score with this one function.
    """
    motors = np.asarray(motors, dtype=float)
    m0, m1 = motors[..., 0], motors[..., 1]
    if not light_task:
        return m0 + m1
    alpha, beta, gamma = weights[:3]
    if len(weights) > 3 and weights[3]:
        big = np.maximum(m0, 0.0) + np.maximum(m1, 0.0)
    else:
        big = np.abs(m0) + np.abs(m1)
    dm = np.abs(np.abs(m0) - np.abs(m1))
    p_ls = np.minimum(np.maximum((np.asarray(light).min(axis=-1) - 50.0) / 450.0, 0.0), 1.0)
    return alpha * big + beta * (1.0 - dm) + gamma * (1.0 - p_ls)


def episode_seed(env_seed: int) -> int:
    """The episode seed the task draws for the first episode of `ens3_mj.load(task, env_seed)`."""
    return int(np.random.RandomState(env_seed).randint(2**31 - 1))


@dataclass(frozen=True)
class EpisodeDraws:
    """Everything an episode seed decides, drawn up front: the start pose and the noise draws
    (uniform in [-1, 1): proximity (steps + 1, 2, 8), light (steps + 1, 8); None if unused)."""

    start_pose: tuple[float, float, float]
    prox_noise: np.ndarray | None
    light_noise: np.ndarray | None
    #: motion noise, uniform [-1, 1) (steps, 3): left, right, rotation; None when off
    motor_noise: np.ndarray | None = None
    #: the drawn robot's IR gains and floors per sensor (robot.ir_model; nominal if noise off)
    ir_params: IrParams | None = None


class Episode:
    """The experiment's per-step logic for one robot in one compiled model."""

    def __init__(self, spec: TaskSpec, model: mujoco.MjModel, noise: bool = True,
                 light: bool | None = None, ir: IrModel | None = None,
                 obstacle_geoms: Sequence[int] | None = None) -> None:
        """`obstacle_geoms`: the ids of the arena's walls and obstacles in `model` (a task
        passes `physics.bind(arena.obstacle_geoms).element_id`); None finds them by the names
        the arena gives them (`spec.layout.obstacle_geom_names`)."""
        self.spec = spec
        self.model = model
        self.noise = noise
        self.sense_light = spec.uses_light if light is None else light
        layout = spec.layout
        self.n_lamps = len(layout.lamps)
        self.sensors = SensorSuite(model, ROBOT, [lamp.name for lamp in layout.lamps])
        robot = spec.robot
        self.levels = NoiseLevels(robot.noise_level("proximity"),
                                  robot.noise_level("proximity_floor"),
                                  robot.noise_level("light"))
        # the IR proximity model (`ir` overrides robot.ir_model: the virtual twin's lookup)
        self.ir = ir or make_ir_model(spec.robot.ir_model, self.levels, spec.robot.ir)
        self.ir_draws: IrParams = self.ir.nominal_params()
        self.substeps = spec.substeps
        self.dt = spec.robot.control_period
        self.max_speed = float(spec.robot.max_speed)
        self.quantize = bool(spec.robot.quantize_speed)
        self.motor_level = robot.noise_level("motor")
        self.latency = int(spec.robot.latency_steps)
        # free joint of the robot: qpos[adr:adr+7] = x y z qw qx qy qz
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ROBOT)
        self.qpos_adr = int(model.jnt_qposadr[model.body_jntadr[root]])
        self.qvel_adr = int(model.jnt_dofadr[model.body_jntadr[root]])
        self.body = self.sensors.body
        self.wheel_qpos = [int(model.jnt_qposadr[mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_JOINT, f"{ROBOT}wheel_{s}")]) for s in ("left", "right")]
        self.wheel_dof = [int(model.jnt_dofadr[mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_JOINT, f"{ROBOT}wheel_{s}")]) for s in ("left", "right")]
        # rolling radius of the wheels in this model (ellipsoid semi-axis along x)
        self.wheel_radius = float(model.geom(f"{ROBOT}wheel_left").size[0])
        if obstacle_geoms is None:
            obstacle_geoms = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)
                              for n in layout.obstacle_geom_names]
        obstacles = {int(g) for g in obstacle_geoms}
        if -1 in obstacles:
            raise ValueError("the model lacks a wall or obstacle of the task's arena")
        self.is_obstacle = np.array([g in obstacles for g in range(model.ngeom)])
        self._obstacle = self.is_obstacle.tolist()  # plain list: cheap per-contact lookups
        self._views: tuple[mujoco.MjData, DataViews] | None = None
        self.lamp_mocap = -1
        if layout.moving_lamp:
            lamp0 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, layout.lamps[0].name)
            self.lamp_mocap = int(model.body_mocapid[lamp0])
        self.weights = fitness_weights(spec)
        self.light_task = spec.experiment == "light"
        self.obstacle_fitness = ObstacleFitness.of(spec)
        self._ring = np.zeros((self.obstacle_fitness.window, 2))  # see window_mean
        # the user's per-step fitness (fitness.function), replacing the built-in term
        self.user_fitness = None
        if spec.fitness_function:
            from .fitness import load_function

            self.user_fitness = load_function(spec.fitness_function)
        self.rest_z = rest_height(spec, model, self.qpos_adr)
        self._motor_noise: np.ndarray | None = None
        self._history: deque = deque(maxlen=self.latency + 1)
        # episode state
        self.t = 0
        self.proximity = np.zeros(8)
        self.light = np.full(8, 500.0)
        self.motors = np.zeros(2)
        self.collided = False
        self.reward = 0.0
        self.fitness = 0.0

    @property
    def obstacle_flags(self) -> list[bool]:
        """Per geom id, whether it is a wall or an obstacle: a contact that involves one is a
        collision. A plain list (cheap per-contact lookups), shared with the fast engine."""
        return self._obstacle

    # -- reset ---------------------------------------------------------------------------
    def draws(self, seed: int) -> EpisodeDraws:
        """The start pose and noise of episode `seed` (a pure function of the seed)."""
        pose_ss, prox_ss, light_ss = np.random.SeedSequence(seed).spawn(3)
        x, y, yaw = sample_start_pose(self.spec.layout, np.random.default_rng(pose_ss))
        n = self.spec.steps + 1
        prox = light = None
        if self.noise:
            prox = np.random.default_rng(prox_ss).uniform(-1.0, 1.0, (n, 2, 8))
            if self.sense_light:
                light = np.random.default_rng(light_ss).uniform(-1.0, 1.0, (n, 8))
        return EpisodeDraws((x, y, yaw), prox, light, motor_noise=self.motor_draws(seed),
                            ir_params=self.draw_ir(seed))

    def motor_draws(self, seed: int) -> np.ndarray | None:
        """Motion-noise draws (steps, 3) of episode `seed`, or None when it is off."""
        if not (self.noise and self.motor_level > 0.0):
            return None
        ss = np.random.SeedSequence(seed, spawn_key=(MOTOR_STREAM,))
        return np.random.default_rng(ss).uniform(-1.0, 1.0, (self.spec.steps, 3))

    def draw_ir(self, seed: int) -> IrParams:
        """The IR gains and floors of episode `seed`'s robot (its own stream, IR_STREAM)."""
        if not self.noise:
            return self.ir.nominal_params()
        ss = np.random.SeedSequence(seed, spawn_key=(IR_STREAM,))
        return self.ir.draw_params(np.random.default_rng(ss))

    def prox_tables(self, draws: EpisodeDraws) -> tuple[np.ndarray, np.ndarray] | None:
        """Per-step (gain, offset) of the proximity readings, (steps + 1, 8) each, or None."""
        if draws.prox_noise is None:
            return None
        return self.ir.noise_tables(draws.ir_params, draws.prox_noise)

    @property
    def ir_params(self) -> dict[str, object]:
        """The current episode's IR sensors: model, per-sensor gain and floor (for traces)."""
        return {"model": self.ir.name, **self.ir_draws.as_dict()}

    def start(self, data: mujoco.MjData, pose: tuple[float, float, float]) -> None:
        """Put the robot at its start pose on freshly reset `data`, lamps at t = 0, forward."""
        self._set_pose(data, *pose)
        if self.lamp_mocap >= 0:
            data.mocap_pos[self.lamp_mocap] = self.lamp_position(0)
        mujoco.mj_forward(self.model, data)

    def lamp_position(self, t: int) -> np.ndarray:
        """Where the moving lamp is put for control step `t` (it moves in `act`)."""
        return self.spec.layout.lamp_position(0, t * self.dt)

    def reset(self, data: mujoco.MjData, seed: int) -> None:
        """Start the episode `seed` on freshly reset `data` (mj_resetData already applied)."""
        draws = self.draws(seed)
        self._prox_noise = draws.prox_noise
        self._light_noise = draws.light_noise
        self._motor_noise = draws.motor_noise
        self.ir_draws = draws.ir_params
        self._prox_tables = self.prox_tables(draws)
        self.start_pose = draws.start_pose
        self.t = 0
        self.motors = np.zeros(2)
        self.collided = False
        self.reward = 0.0
        self.fitness = 0.0
        self._ring[:] = 0.0
        self.start(data, draws.start_pose)
        self._read(data)
        self._history.clear()
        self._history.extend([(self.proximity, self.light)] * (self.latency + 1))

    # -- one control step -------------------------------------------------------------------
    def act(self, data: mujoco.MjData, action: np.ndarray) -> None:
        """Apply the two motor signals (in [-1, 1]) for the coming control period. A NaN or
        infinite signal is refused (ValueError) before it reaches MuJoCo's controls: the
        lockstep evaluator scores such a rollout as failed, and so must every caller."""
        try:
            a = np.asarray(action, dtype=float)
        except (TypeError, ValueError):
            a = np.empty(0)
        if a.shape != (2,):
            raise ValueError(f"the action must be 2 motor signals [left, right] in [-1, 1], "
                             f"got {np.asarray(action, dtype=object).tolist()!r:.60}")
        m = np.clip(a, -1.0, 1.0)
        if not (math.isfinite(m[0]) and math.isfinite(m[1])):
            raise ValueError(f"non-finite motor signals {m.tolist()}: the controller's outputs "
                             "must be finite numbers")
        self.motors = m
        speed = m * self.max_speed
        data.ctrl[:2] = self.wheel_commands(np.rint(speed) if self.quantize else speed)
        self._move_lamps(data)

    def wheel_commands(self, speed: np.ndarray) -> np.ndarray:
        """The commanded wheel speeds (2,) with this control step's motion noise."""
        noise = None if self._motor_noise is None else self._motor_noise[self.t]
        return motor_commands(np.asarray(speed, dtype=float), noise, self.motor_level)

    @property
    def observed_proximity(self) -> np.ndarray:
        """The proximity readings the network acts on: `latency` control periods old."""
        return self._history[0][0] if self._history else self.proximity

    @property
    def observed_light(self) -> np.ndarray:
        """The light readings the network acts on: `latency` control periods old."""
        return self._history[0][1] if self._history else self.light

    def sense(self, data: mujoco.MjData) -> None:
        """After the physics of a control step: read sensors, detect collision, score."""
        mujoco.mj_kinematics(self.model, data)
        self.t += 1
        before = self.proximity  # the readings this step began with (the fm variant's i)
        self._read(data)
        self._history.append((self.proximity, self.light))
        self.collided = self.collided or self._collision(data)
        f = self.obstacle_fitness
        if self.user_fitness is not None:
            self.reward = float(self.user_step(data)[0])
        elif self.light_task or not f.windowed:
            self.reward = float(step_reward(self.light_task, self.weights, self.motors,
                                            self.light))
        else:
            self._ring[(self.t - 1) % f.window] = self.motors
            mean = window_mean(self._ring[None], np.array([min(self.t, f.window)]))[0]
            self.reward = float(obstacle_reward(f, self.motors, mean, before))
        self.fitness += self.reward

    def user_step(self, data: mujoco.MjData) -> np.ndarray:
        """This step's value of the user's fitness function (a batch of one)."""
        from .fitness import Step, check

        x, y, yaw = self.pose(data)
        pose = np.array([[x, y, yaw]])
        # light readings when the task senses light (its inputs), else the dark value
        light = self.light if self.spec.uses_light else np.full(8, LIGHT_DARK)
        step = Step.of(self.motors[None], self.proximity[None],
                       np.asarray(light, dtype=float)[None], np.array([self.collided]), pose,
                       self.lamp_positions(data)[None], np.array([self.t]))
        return check(self.spec.fitness_function, self.user_fitness, step)

    def done(self) -> bool:
        return self.t >= self.spec.steps or (self.spec.terminate_on_collision and self.collided)

    def step(self, data: mujoco.MjData, action: np.ndarray) -> None:
        """act + physics + sense: the fast path's whole control step."""
        self.act(data, action)
        mujoco.mj_step(self.model, data, self.substeps)
        self.sense(data)

    # -- helpers -----------------------------------------------------------------------------
    def views(self, data: mujoco.MjData) -> DataViews:
        """Views of `data` that sensing reads, taken once per MjData."""
        if self._views is None or self._views[0] is not data:
            self._views = (data, self.sensors.views(data))
        return self._views[1]

    def _read(self, data: mujoco.MjData) -> None:
        t = self.t
        v = self.views(data)
        self.sensors.read_rays(data)
        if self.noise:
            gain, offset = self._prox_tables
            self.proximity = self.ir.readings(v.rays[None], gain[t][None], offset[t][None])[0]
        else:
            self.proximity = self.ir.readings(v.rays[None])[0]
        if self.sense_light:
            gain = light_noise(self._light_noise[t], self.levels)[None] if self.noise else None
            self.light = self.sensors.light_batch([data], v.sites[None], v.xmat[None],
                                                  v.lamps[None], gain)[0]

    def _collision(self, data: mujoco.MjData) -> bool:
        # The robot is the only moving body (lamps do not collide), so any contact that
        # involves a wall or obstacle geom is the robot touching it.
        if not data.ncon:
            return False
        obstacle = self._obstacle
        return any(obstacle[a] or obstacle[b] for a, b in data.contact.geom.tolist())

    def _move_lamps(self, data: mujoco.MjData) -> None:
        if self.lamp_mocap >= 0:
            data.mocap_pos[self.lamp_mocap] = self.lamp_position(self.t)

    def place(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        """Put the robot at (x, y, yaw) at rest and read the sensors (calibration, tests)."""
        self._set_pose(data, x, y, yaw)
        data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, data)
        self._read(data)

    def _set_pose(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        a = self.qpos_adr
        data.qpos[a:a + 3] = (x, y, self.rest_z)
        data.qpos[a + 3:a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))

    def pose(self, data: mujoco.MjData) -> tuple[float, float, float]:
        """(x, y, yaw) of the robot."""
        a = self.qpos_adr
        w, _, _, z = data.qpos[a + 3:a + 7]
        return float(data.qpos[a]), float(data.qpos[a + 1]), 2.0 * math.atan2(z, w)

    def odometry(self, data: mujoco.MjData) -> tuple[int, int]:
        """Wheel counters in pulses (1/12 mm of rim travel)."""
        r = self.wheel_radius
        return tuple(int(round(data.qpos[q] * r * PULSES_PER_M)) for q in self.wheel_qpos)

    def wheel_speeds(self, data: mujoco.MjData) -> tuple[int, int]:
        """Wheel speeds in pulses / 10 ms."""
        r, per = self.wheel_radius, 1.0 / SPEED_PERIOD
        return tuple(int(round(data.qvel[q] * r * PULSES_PER_M / per)) for q in self.wheel_dof)

    def lamp_positions(self, data: mujoco.MjData) -> np.ndarray:
        return np.array([data.xpos[b] for b in self.sensors.lamps]).reshape(-1, 3)


def rest_height(spec: TaskSpec, model: mujoco.MjModel, qpos_adr: int) -> float:
    """Height of the robot's root standing at rest on its wheels and supports in `model`.

    The robot is put level at z = 0 (wheels and supports just touching the floor) at a start
    pose of the arena, clear of walls and obstacles, and let settle for SETTLE_SECONDS with the
    wheels braked: the soft contacts sink it by a fraction of a millimetre. Starting there, a
    robot does not drop at reset (dropping from z = 0 sank it 2.9 mm in the first physics step).
    A pure function of the model, so the composer task and the evaluator agree on it.
    """
    data = mujoco.MjData(model)
    x, y, yaw = sample_start_pose(spec.layout, np.random.default_rng(0))
    data.qpos[qpos_adr:qpos_adr + 3] = (x, y, 0.0)
    data.qpos[qpos_adr + 3:qpos_adr + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, int(round(SETTLE_SECONDS / model.opt.timestep)))
    return float(data.qpos[qpos_adr + 2])
