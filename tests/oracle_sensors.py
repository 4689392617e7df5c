"""The plain reference of the sensor model, used only by the tests: one robot, written like the
model in ens3_mj/sensors.py's docstring, that the batch code (`IrModel.readings`,
`light_readings`, `_angular_sensitivity`) must equal bit for bit
(tests/test_evaluator.py::test_batch_sensing_equals_reference_implementation)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from ens3_mj.sensors import (
    ACCEPTANCE_DEG,
    ARENA_GROUP,
    LIGHT_BRIGHT,
    LIGHT_DARK,
    N_SENSORS,
    PROX_MAX,
    PROX_TABLE_MM,
    PROX_TABLE_READING,
    NoiseLevels,
    SensorSuite,
    light_angle_gain,
    light_darkening,
)


def proximity(s: SensorSuite, data: mujoco.MjData, noise: np.ndarray | None = None,
              levels: NoiseLevels | None = None) -> np.ndarray:
    """8 readings 0..1023 (the roadnarrows table); `noise` is (2, 8) uniform [-1, 1) draws,
    or None for none."""
    levels = NoiseLevels() if levels is None else levels
    d_mm = s.ray_distances(data) * 1000.0
    clean = (np.interp(d_mm, PROX_TABLE_MM, PROX_TABLE_READING) * s._fan_weight).max(1)
    if noise is None:
        return np.rint(clean)
    noisy = clean * (1.0 + levels.proximity * noise[0]) + levels.proximity_floor * 0.5 * (
        noise[1] + 1.0)
    return np.clip(np.rint(noisy), 0.0, PROX_MAX)


def light(s: SensorSuite, data: mujoco.MjData, noise: np.ndarray | None = None,
          levels: NoiseLevels | None = None) -> np.ndarray:
    """8 readings, ~500 dark .. 50 bright; `noise` is 8 uniform [-1, 1) draws or None.

    Occlusion is decided by the line of sight from the robot's centre (at sensor height)
    to the lamp: one ray per lamp, the sensors being within 27 mm of the centre.
    """
    levels = NoiseLevels() if levels is None else levels
    darkening = np.zeros(N_SENSORS)
    if len(s.lamps):
        pos = data.site_xpos[s.ls_sites]
        axis = data.site_xmat[s.ls_sites][:, [0, 3, 6]]  # site x axes in world frame
        centre = data.site_xpos[s.centre]
        for lamp in s.lamps:
            target = data.xpos[lamp]
            los = target - centre
            los_len = math.sqrt(los @ los)
            hit = mujoco.mj_ray(s.model, data, centre, los / los_len, ARENA_GROUP, 1,
                                s.body, s._hit)
            if 0.0 <= hit < los_len:
                continue
            v = target - pos
            dist = np.sqrt((v * v).sum(axis=1))
            darkening += light_angle_gain(v, dist, axis) * light_darkening(dist)
    clean = np.maximum(LIGHT_BRIGHT, LIGHT_DARK - darkening)
    if noise is None:
        return np.rint(clean)
    return np.rint(clean * (1.0 + levels.light * noise))


def angular_sensitivity(cos_angle: np.ndarray) -> np.ndarray:
    """cos(1.5 theta) inside +-60 degrees, 0 outside (KSim's acceptance law)."""
    theta = np.arccos(np.clip(cos_angle, -1.0, 1.0))
    return np.where(theta < np.radians(ACCEPTANCE_DEG), np.cos(1.5 * theta), 0.0)
