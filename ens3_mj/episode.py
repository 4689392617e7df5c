"""One episode of an experiment, on a raw MjModel/MjData: reset, act, sense, score.

Both the dm_control task (`ens3_mj.tasks`) and the fast evaluator (`ens3_mj.evaluator`) drive
the simulation through this class, in the same order of calls, so a genome scores the same in
either (a test checks it step by step). The order within a control step is:

  act(action)   -> motor signals clipped to [-1, 1], wheel speeds set, lamps moved
  n x mj_step   -> physics (n = control_period / physics_timestep)
  sense()       -> kinematics refreshed, sensors read (with this step's noise), collision
                   checked, the step's fitness term computed

Randomness: an episode seed gives, through numpy SeedSequence, independent streams for the
start pose, the proximity noise and the light noise, drawn up front for the whole episode, so
skipping light sensing (obstacle task) leaves every other number unchanged.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .arenas import lamp_position, sample_start_pose
from .config import TaskSpec
from .sensors import NoiseLevels, SensorSuite

ROBOT = "khepera/"


def episode_seed(env_seed: int) -> int:
    """The episode seed the task draws for the first episode of `ens3_mj.load(task, env_seed)`."""
    return int(np.random.RandomState(env_seed).randint(2**31 - 1))


class Episode:
    """The experiment's per-step logic for one robot in one compiled model."""

    def __init__(self, spec: TaskSpec, model: mujoco.MjModel, noise: bool = True,
                 light: bool | None = None) -> None:
        self.spec = spec
        self.model = model
        self.noise = noise
        self.sense_light = spec.uses_light if light is None else light
        arena = spec.arena
        self.n_lamps = len(arena.get("lamps") or [])
        self.sensors = SensorSuite(model, ROBOT, [f"lamp{i}" for i in range(self.n_lamps)])
        nl = spec.robot.noise
        self.levels = NoiseLevels(float(nl.get("proximity", 0.1)),
                                  float(nl.get("proximity_floor", 10.0)),
                                  float(nl.get("light", 0.05)))
        self.substeps = spec.substeps
        self.dt = spec.robot.control_period
        self.max_speed = float(spec.robot.max_speed)
        self.quantize = bool(spec.robot.quantize_speed)
        # free joint of the robot: qpos[adr:adr+7] = x y z qw qx qy qz
        root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ROBOT)
        self.qpos_adr = int(model.jnt_qposadr[model.body_jntadr[root]])
        self.qvel_adr = int(model.jnt_dofadr[model.body_jntadr[root]])
        self.body = self.sensors.body
        self.wheel_qpos = [int(model.jnt_qposadr[mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_JOINT, f"{ROBOT}wheel_{s}")]) for s in ("left", "right")]
        self.wheel_dof = [int(model.jnt_dofadr[mujoco.mj_name2id(
            model, mujoco.mjtObj.mjOBJ_JOINT, f"{ROBOT}wheel_{s}")]) for s in ("left", "right")]
        obstacles = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n)
                     for n in self._obstacle_names()}
        self.is_obstacle = np.array([g in obstacles for g in range(model.ngeom)])
        self.lamp_mocap = -1
        if self.n_lamps and arena.get("lamp_motion") is not None:
            lamp0 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "lamp0")
            self.lamp_mocap = int(model.body_mocapid[lamp0])
        self.alpha = spec.fitness.get("alpha", 0.0)
        self.beta = spec.fitness.get("beta", 0.0)
        self.gamma = spec.fitness.get("gamma", 0.0)
        self.light_task = spec.experiment == "light"
        # episode state
        self.t = 0
        self.proximity = np.zeros(8)
        self.light = np.full(8, 500.0)
        self.motors = np.zeros(2)
        self.collided = False
        self.reward = 0.0
        self.fitness = 0.0

    def _obstacle_names(self) -> list[str]:
        names = ["wall_north", "wall_south", "wall_east", "wall_west"]
        names += [f"obstacle{i}" for i in range(len(self.spec.arena.get("obstacles") or []))]
        return names

    # -- reset ---------------------------------------------------------------------------
    def reset(self, data: mujoco.MjData, seed: int) -> None:
        """Start the episode `seed` on freshly reset `data` (mj_resetData already applied)."""
        pose_ss, prox_ss, light_ss = np.random.SeedSequence(seed).spawn(3)
        x, y, yaw = sample_start_pose(self.spec.arena, np.random.default_rng(pose_ss))
        n = self.spec.steps + 1
        if self.noise:
            self._prox_noise = np.random.default_rng(prox_ss).uniform(-1.0, 1.0, (n, 2, 8))
            self._light_noise = (np.random.default_rng(light_ss).uniform(-1.0, 1.0, (n, 8))
                                 if self.sense_light else None)
        a = self.qpos_adr
        data.qpos[a:a + 3] = (x, y, 0.0)
        data.qpos[a + 3:a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        self.start_pose = (x, y, yaw)
        self.t = 0
        self.motors = np.zeros(2)
        self.collided = False
        self.reward = 0.0
        self.fitness = 0.0
        self._move_lamps(data)
        mujoco.mj_forward(self.model, data)
        self._read(data)

    # -- one control step -------------------------------------------------------------------
    def act(self, data: mujoco.MjData, action: np.ndarray) -> None:
        """Apply the two motor signals (in [-1, 1]) for the coming control period."""
        m = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        self.motors = m
        speed = m * self.max_speed
        data.ctrl[:2] = np.rint(speed) if self.quantize else speed
        self._move_lamps(data)

    def sense(self, data: mujoco.MjData) -> None:
        """After the physics of a control step: read sensors, detect collision, score."""
        mujoco.mj_kinematics(self.model, data)
        self.t += 1
        self._read(data)
        self.collided = self.collided or self._collision(data)
        m0, m1 = self.motors
        if self.light_task:
            big = abs(m0) + abs(m1)
            dm = abs(abs(m0) - abs(m1))
            p_ls = min(max((self.light.min() - 50.0) / 450.0, 0.0), 1.0)
            self.reward = self.alpha * big + self.beta * (1.0 - dm) + self.gamma * (1.0 - p_ls)
        else:
            self.reward = m0 + m1
        self.fitness += self.reward

    def done(self) -> bool:
        return self.t >= self.spec.steps or (self.spec.terminate_on_collision and self.collided)

    def step(self, data: mujoco.MjData, action: np.ndarray) -> None:
        """act + physics + sense: the fast path's whole control step."""
        self.act(data, action)
        mujoco.mj_step(self.model, data, self.substeps)
        self.sense(data)

    # -- helpers -----------------------------------------------------------------------------
    def _read(self, data: mujoco.MjData) -> None:
        t = self.t
        self.sensors.read_rays(data)
        self.proximity = self.sensors.proximity(
            data, self._prox_noise[t] if self.noise else None, self.levels)
        if self.sense_light:
            self.light = self.sensors.light(
                data, self._light_noise[t] if self.noise else None, self.levels)

    def _collision(self, data: mujoco.MjData) -> bool:
        # The robot is the only moving body (lamps do not collide), so any contact that
        # involves a wall or obstacle geom is the robot touching it.
        n = data.ncon
        return bool(n) and bool(self.is_obstacle[data.contact.geom[:n]].any())

    def _move_lamps(self, data: mujoco.MjData) -> None:
        if self.lamp_mocap >= 0:
            data.mocap_pos[self.lamp_mocap] = lamp_position(self.spec.arena, 0, self.t * self.dt)

    def place(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        """Put the robot at (x, y, yaw) at rest and read the sensors (calibration, tests)."""
        a = self.qpos_adr
        data.qpos[a:a + 3] = (x, y, 0.0)
        data.qpos[a + 3:a + 7] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, data)
        self._read(data)

    def pose(self, data: mujoco.MjData) -> tuple[float, float, float]:
        """(x, y, yaw) of the robot."""
        a = self.qpos_adr
        w, _, _, z = data.qpos[a + 3:a + 7]
        return float(data.qpos[a]), float(data.qpos[a + 1]), 2.0 * math.atan2(z, w)

    def odometry(self, data: mujoco.MjData) -> tuple[int, int]:
        """Wheel counters in pulses (1/12 mm of rim travel)."""
        return tuple(int(round(data.qpos[q] * 0.0075 * 12000.0)) for q in self.wheel_qpos)

    def wheel_speeds(self, data: mujoco.MjData) -> tuple[int, int]:
        """Wheel speeds in pulses / 10 ms."""
        return tuple(int(round(data.qvel[q] * 0.0075 * 12000.0 / 100.0)) for q in self.wheel_dof)

    def lamp_positions(self, data: mujoco.MjData) -> np.ndarray:
        return np.array([data.xpos[b] for b in self.sensors.lamps]).reshape(-1, 3)
