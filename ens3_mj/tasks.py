"""The paper's experiments as dm_control composer tasks.

Each task reads like the experiment it defines: a Khepera in an arena, a start pose drawn per
episode, the per-step fitness as the reward, and the end of the episode. The per-step logic
itself lives in `ens3_mj.episode.Episode`, shared with the fast evaluator.
"""

from __future__ import annotations

import numpy as np
from dm_control import composer
from dm_control.composer.observation import observable
from dm_env import specs

from .arenas import KheperaArena
from .config import TaskSpec
from .episode import Episode
from .robot import Khepera
from .sensors import ir_fan


class KheperaTask(composer.Task):
    """A Khepera in a walled arena; the action is the two motor signals in [-1, 1]."""

    def __init__(self, spec: TaskSpec, noise: bool = True) -> None:
        self.spec = spec
        self.noise = noise
        self._arena = KheperaArena(spec.layout)
        self._arena.mjcf_model.option.timestep = spec.robot.physics_timestep
        self.robot = Khepera(fan_deg=ir_fan(spec.robot.ir_model))
        self._arena.add_free_entity(self.robot)
        self.set_timesteps(control_timestep=spec.robot.control_period,
                           physics_timestep=spec.robot.physics_timestep)
        self.episode: Episode | None = None
        self._task_observables = {
            # what the network acts on: readings robot.latency_steps control periods old
            "proximity": observable.Generic(
                lambda physics: self.episode.observed_proximity.copy()),
            "light": observable.Generic(lambda physics: self.episode.observed_light.copy()),
        }
        for obs in self._task_observables.values():
            obs.enabled = True

    @property
    def root_entity(self) -> KheperaArena:
        return self._arena

    @property
    def task_observables(self) -> dict:
        return self._task_observables

    def action_spec(self, physics) -> specs.BoundedArray:
        # bounds shaped (2,) like the action (a 0-d bound makes the natural
        # `Box(spec.minimum, spec.maximum)` a scalar box)
        return specs.BoundedArray((2,), np.float64, np.full(2, -1.0), np.full(2, 1.0),
                                  name="motor_left,motor_right")

    def after_compile(self, physics, random_state) -> None:
        # always sense light here: observations include both modalities in every task; the
        # collision geoms are the arena's own, found in the compiled model through bind
        obstacles = physics.bind(self._arena.obstacle_geoms).element_id
        self.episode = Episode(self.spec, physics.model.ptr, noise=self.noise, light=True,
                               obstacle_geoms=[int(g) for g in obstacles])

    def initialize_episode(self, physics, random_state) -> None:
        self.episode.reset(physics.data.ptr, int(random_state.randint(2**31 - 1)))

    def before_step(self, physics, action, random_state) -> None:
        self.episode.act(physics.data.ptr, action)

    def after_step(self, physics, random_state) -> None:
        self.episode.sense(physics.data.ptr)

    def get_reward(self, physics) -> float:
        return float(self.episode.reward)

    def should_terminate_episode(self, physics) -> bool:
        return self.episode.done()

    def get_discount(self, physics) -> float:
        return 0.0 if self.episode.collided and self.spec.terminate_on_collision else 1.0


class ObstacleAvoidance(KheperaTask):
    """Paper 3.1: go straight ahead as long and as fast as possible; a collision ends it.

    Reward per step M0 + M1 (F1 is its sum; at most 2 x 5000 = 10000).
    """


class LightSeeking(KheperaTask):
    """Paper 3.2: find a light source fast and move towards it (follow it when it moves).

    Reward per step alpha*M + beta*(1 - dM) + gamma*(1 - P_ls), see Episode.sense.
    """


TASK_CLASSES = {"obstacle": ObstacleAvoidance, "light": LightSeeking}


def make_task(spec: TaskSpec, noise: bool = True) -> KheperaTask:
    return TASK_CLASSES[spec.experiment](spec, noise=noise)


def load(task, seed: int | None = None, noise: bool = True, overrides: list[str] | None = None):
    """The task as a dm_env `composer.Environment` (observations `proximity`, `light`).

    `task` is a task name (see `known_tasks()`) or a `TaskSpec`; `seed` seeds the
    environment's random state (start poses and sensor noise of its episodes).
    """
    from .config import load_spec

    spec = load_spec(task, overrides)
    return composer.Environment(
        make_task(spec, noise=noise),
        random_state=seed,
        strip_singleton_obs_buffer_dim=True,
        recompile_mjcf_every_episode=False,
        legacy_step=False,
    )
