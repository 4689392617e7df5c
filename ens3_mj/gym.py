"""Gymnasium environments for every task (`pip install -e '.[gym]'`), registered when this
module is imported: `import ens3_mj.gym` then `gymnasium.make("ens3_mj/Khepera-obstacle-v0")`,
or in one call `gymnasium.make("ens3_mj.gym:ens3_mj/Khepera-obstacle-v0")` (Gymnasium 1.x
imports the module before the id; it no longer loads entry-point plugins).

Written directly on the composer environment rather than through Shimmy's dm_control
wrapper: the observation bounds (10-bit sensor counts), `terminated` (a collision) versus
`truncated` (the episode's step limit) and Gymnasium's `reset(seed=)` reseeding the task's own
random state need the task's knowledge, and one dependency less."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

#: the Khepera's sensors are 10-bit counts (proximity 0 far .. 1023 touching, ambient light
#: 0 bright .. ~500 dark)
SENSOR_MAX = 1023.0


def env_id(task: str) -> str:
    return f"ens3_mj/Khepera-{task}-v0"


class KheperaEnv(gymnasium.Env):
    """One ens3-mj task in the Gymnasium API. Observations: {"proximity", "light"} raw
    readings (8 each, float64); actions: the two motor signals in [-1, 1]; reward: the
    task's per-step fitness term (the episode's return is F1 / F2)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, task: str = "obstacle", overrides: list[str] | None = None,
                 noise: bool = True) -> None:
        from .tasks import load

        self._env = load(task, seed=0, noise=noise, overrides=overrides)
        self.spec_task = self._env.task.spec
        box = spaces.Box(0.0, SENSOR_MAX, shape=(8,), dtype=np.float64)
        self.observation_space = spaces.Dict({"proximity": box, "light": box})
        a = self._env.action_spec()
        self.action_space = spaces.Box(np.asarray(a.minimum, np.float32),
                                       np.asarray(a.maximum, np.float32), shape=a.shape,
                                       dtype=np.float32)

    def _obs(self, ts: Any) -> dict[str, np.ndarray]:
        return {k: np.clip(np.asarray(ts.observation[k], np.float64), 0.0, SENSOR_MAX)
                for k in ("proximity", "light")}

    def reset(self, *, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        if seed is not None:  # the task draws start pose, robot and noise from this state
            self._env.random_state.seed(int(seed) % 2**32)
        return self._obs(self._env.reset()), {}

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be 2 finite motor signals, got {action!r}")
        ts = self._env.step(a)
        episode = self._env.task.episode
        terminated = bool(ts.last() and episode.collided and self.spec_task.terminate_on_collision)
        truncated = bool(ts.last() and not terminated)
        return (self._obs(ts), float(ts.reward), terminated, truncated,
                {"collided": bool(episode.collided)})

    def close(self) -> None:
        if self._env is not None:  # Gymnasium allows close() twice
            self._env.close()
            self._env = None


def register_envs() -> None:
    """Register `ens3_mj/Khepera-TASK-v0` for every task in the package's tasks/."""
    from .config import known_tasks

    for task in known_tasks():
        if env_id(task) not in gymnasium.registry:
            gymnasium.register(id=env_id(task), entry_point="ens3_mj.gym:KheperaEnv",
                               kwargs={"task": task}, disable_env_checker=False)


register_envs()
