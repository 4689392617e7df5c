"""A simulated Khepera behind the `Robot` interface: the task's arena in MuJoCo.

It steps the same model and the same per-step code (`Episode`) as evolution, one control
period at a time, either in real time on its own thread (`start()`, for the virtual Khepera on
a pseudo-terminal) or on demand (`advance()`), and answers reads with the latest readings, so a
controller loop cannot tell it from a robot on a serial line.

`twin_day=N` makes it a virtual twin of the measured Khepera II (data/khepera2_ir_measured.json):
its IR sensors read that calibration day's own per-sensor curves (`sensors.TwinIr`) instead of
the statistical model evolution used; motion and timing come from the task config as usual.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time

import mujoco
import numpy as np

from ..config import TaskSpec
from ..episode import Episode, episode_seed
from ..evaluation import compile_model
from ..sensors import TwinIr


class SimRobot:
    """MuJoCo-backed Khepera; speeds in pulses / 10 ms, readings in Khepera units."""

    def __init__(self, spec: TaskSpec, seed: int = 0, noise: bool = True,
                 max_seconds: float = 3600.0, twin_day: int | None = None) -> None:
        steps = int(math.ceil(max_seconds / spec.robot.control_period))
        ir = None
        if twin_day is not None:  # a twin of the measured robot: its sensors cast the fan
            spec = dataclasses.replace(spec, robot=dataclasses.replace(
                spec.robot, ir_model="measured"))
            ir = TwinIr(twin_day, params=spec.robot.ir)
        self.spec = dataclasses.replace(spec, steps=steps)
        self.model = compile_model(self.spec)
        self.data = mujoco.MjData(self.model)
        self.episode = Episode(self.spec, self.model, noise=noise, light=True, ir=ir)
        self.lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self.reset(seed)

    # -- simulation --------------------------------------------------------------------------
    def reset(self, seed: int) -> None:
        with self.lock:
            mujoco.mj_resetData(self.model, self.data)
            self.episode.reset(self.data, episode_seed(seed))
            self._speeds = (0, 0)
            self._odo_offset = np.zeros(2)
            self.path: list[tuple[float, float, float]] = [self.episode.pose(self.data)]
            self.collisions = 0

    @property
    def time(self) -> float:
        return self.episode.t * self.spec.robot.control_period

    def advance(self, periods: int = 1) -> None:
        """Simulate `periods` control periods with the current wheel speeds."""
        ep, d = self.episode, self.data
        for _ in range(periods):
            with self.lock:
                if ep.t >= self.spec.steps:
                    return
                left, right = self._speeds
                ep.act(d, np.array([left, right], dtype=float) / ep.max_speed)
                # exact integer speeds, even above max_speed, with the same motion noise as in
                # evolution (the serial link itself adds the latency: the readings stay fresh)
                d.ctrl[:2] = ep.wheel_commands(np.array([left, right], dtype=float))
                mujoco.mj_step(self.model, d, ep.substeps)
                was = ep.collided
                ep.collided = False
                ep.sense(d)
                self.collisions += int(ep.collided)
                ep.collided = was or ep.collided
                self.path.append(ep.pose(d))

    def start(self, time_scale: float = 1.0) -> None:
        """Run in real time (or `time_scale` times faster) on a daemon thread."""
        period = self.spec.robot.control_period / time_scale
        self._running.set()

        def loop() -> None:
            next_t = time.monotonic()
            while self._running.is_set():
                self.advance()
                next_t += period
                delay = next_t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    next_t = time.monotonic()

        self._thread = threading.Thread(target=loop, name="sim-khepera", daemon=True)
        self._thread.start()

    def stop_simulation(self) -> None:
        self._running.clear()
        if self._thread is not None:
            self._thread.join(timeout=2)
            self._thread = None

    # -- Robot interface ---------------------------------------------------------------------
    def read_proximity(self) -> np.ndarray:
        with self.lock:
            return self.episode.proximity.astype(int)

    def read_light(self) -> np.ndarray:
        with self.lock:
            return self.episode.light.astype(int)

    def set_speeds(self, left: int, right: int) -> None:
        with self.lock:
            self._speeds = (int(left), int(right))

    def read_speeds(self) -> tuple[int, int]:
        with self.lock:
            return self.episode.wheel_speeds(self.data)

    def read_odometry(self) -> tuple[int, int]:
        with self.lock:
            left, right = self.episode.odometry(self.data)
            return int(left - self._odo_offset[0]), int(right - self._odo_offset[1])

    def set_odometry(self, left: int, right: int) -> None:
        with self.lock:
            raw = self.episode.odometry(self.data)
            self._odo_offset = np.array([raw[0] - left, raw[1] - right], dtype=float)

    def stop(self) -> None:
        self.set_speeds(0, 0)
