"""User fitness functions: `fitness.function: package.module:name` in a task file or on the
command line replaces the experiment's built-in per-step term (F1, its variants, or F2).

The function is called once per control step with a `Step` whose arrays have one row per
robot (the composer task passes one row, the fast evaluator a batch) and returns one float
per row; an episode's fitness is the sum of its steps' values, as with F1 and F2. Rows are
independent episodes: write the function with elementwise numpy operations (and reductions
over a row's own last axis), so that a robot's score does not depend on the rows beside it;
the composer task and the evaluator then give identical scores (tests/test_user_fitness.py).

    # my_fitness.py, beside the task file or anywhere on the Python path
    import numpy as np
    def forward_and_clear(step):
        speed = step.motors.sum(axis=-1) / 2            # mean wheel signal, in [-1, 1]
        return speed * (1 - step.proximity.max(axis=-1) / 1023) * ~step.collided

    python -m ens3_mj.evolve task=obstacle fitness.function=my_fitness:forward_and_clear
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import UserError


@dataclass(frozen=True)
class Step:
    """What one control step of B robots gives a fitness function (all after the step).

    motors         (B, 2) the network's motor signals [left, right], in [-1, 1]
    proximity      (B, 8) IR proximity readings at the new pose, 0..1023 (near: high)
    light          (B, 8) ambient-light readings at the new pose, ~50 (bright)..500 (dark);
                   500 when the task's inputs have no light
    collided       (B,) bool: the robot has touched a wall or an obstacle in this episode
    pose           (B, 3) x, y in m and yaw in rad after the step
    lamp_distance  (B,) horizontal distance in m from the robot to its nearest lamp (inf
                   without lamps)
    t              (B,) control steps taken in this episode, this one included (1, 2, ...)
    """

    motors: np.ndarray
    proximity: np.ndarray
    light: np.ndarray
    collided: np.ndarray
    pose: np.ndarray
    lamp_distance: np.ndarray
    t: np.ndarray


    @classmethod
    def of(cls, motors: np.ndarray, proximity: np.ndarray, light: np.ndarray,
           collided: np.ndarray, pose: np.ndarray, lamps: np.ndarray, t: np.ndarray) -> Step:
        """The Step of B robots from their quantities and their lamps' world positions
        (B, m, 3): the one place the composer task and the evaluator build it."""
        return cls(motors=motors, proximity=proximity, light=light, collided=collided,
                   pose=pose, lamp_distance=lamp_distance(pose[:, :2], lamps), t=t)


FitnessFunction = Callable[[Step], np.ndarray]


def lamp_distance(xy: np.ndarray, lamps: np.ndarray) -> np.ndarray:
    """(B,) horizontal distance from each robot (B, 2) to its nearest lamp (B, m, 3 world
    positions); inf where there is none."""
    if lamps.shape[1] == 0:
        return np.full(len(xy), math.inf)
    d = lamps[..., :2] - xy[:, None, :]
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]).min(axis=-1)


_cache: dict[str, FitnessFunction] = {}


def load_function(ref: str) -> FitnessFunction:
    """The function `module:name` names, imported and checked on a probe step: one line
    (UserError) for a reference that does not resolve, a non-callable, or a function whose
    result on the probe is not one finite float per row."""
    if ref in _cache:
        return _cache[ref]
    mod, sep, name = ref.partition(":")
    if not sep or not mod or not name:
        raise UserError(f"fitness.function={ref!r} must be module:function "
                        "(e.g. fitness.function=my_fitness:forward_and_clear)")
    try:
        module = importlib.import_module(mod)
    except Exception as exc:  # noqa: BLE001 - the user's module: any error is theirs
        raise UserError(f"fitness.function={ref}: cannot import {mod} ({type(exc).__name__}: "
                        f"{exc}); put {mod}.py on the Python path (e.g. the current folder)"
                        ) from None
    fn = getattr(module, name, None)
    if not callable(fn):
        raise UserError(f"fitness.function={ref}: {mod} has no function {name!r}; name one "
                        "it defines")
    probe = Step(motors=np.array([[0.5, 0.5], [-0.2, 0.7]]),
                 proximity=np.array([[0.0] * 8, [500.0] * 8]),
                 light=np.array([[500.0] * 8, [60.0] * 8]),
                 collided=np.array([False, True]), pose=np.zeros((2, 3)),
                 lamp_distance=np.array([math.inf, 0.3]), t=np.array([1, 2]))
    check(ref, fn, probe)
    _cache[ref] = fn
    return fn


def check(ref: str, fn: FitnessFunction, step: Step) -> np.ndarray:
    """`fn(step)` as (B,) floats, or one line (UserError) saying what is wrong with it."""
    n = len(step.motors)
    try:
        out = np.asarray(fn(step), dtype=float)
    except Exception as exc:  # noqa: BLE001 - the user's function: any error is theirs
        raise UserError(f"fitness.function={ref} raised {type(exc).__name__}: {exc}; fix the "
                        "function (it gets an ens3_mj.fitness.Step)") from None
    if out.shape == () and n == 1:
        out = out.reshape(1)
    if out.shape != (n,):
        raise UserError(f"fitness.function={ref} returned shape {out.shape} for {n} robots; "
                        "return one float per row of step.motors")
    if not np.isfinite(out).all():
        raise UserError(f"fitness.function={ref} returned a non-finite value "
                        f"({out[~np.isfinite(out)][0]}) at step {int(step.t.min())}; "
                        "return finite floats")
    return out
