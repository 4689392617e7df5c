"""The robot model, its sensors, arenas and the dm_control tasks: real physics, no mocks."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

import ens3_mj
from ens3_mj import calibrate
from ens3_mj.config import load_spec
from ens3_mj.episode import Episode
from ens3_mj.errors import UserError
from ens3_mj.evaluation import compile_model
from ens3_mj.paths import model_path
from ens3_mj.sensors import PROX_TABLE_MM, PROX_TABLE_READING


def test_model_loads_on_its_own_with_named_parts():
    m = mujoco.MjModel.from_xml_path(str(model_path("khepera.xml")))
    names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(m.nsite)}
    assert {f"ir{i}" for i in range(8)} <= names and {f"ls{i}" for i in range(8)} <= names
    assert [m.actuator(i).name for i in range(m.nu)] == ["motor_left", "motor_right"]
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert 0.07 <= m.body_subtreemass[1] <= 0.09  # about 80 g
    mujoco.MjModel.from_xml_path(str(model_path("scene.xml")))


def test_dm_control_physics_builds():
    env = ens3_mj.load("obstacle", seed=0)
    ts = env.reset()
    assert ts.observation["proximity"].shape == (8,)
    assert ts.observation["light"].shape == (8,)
    assert env.action_spec().shape == (2,)


def test_unknown_task_lists_known_tasks():
    with pytest.raises(UserError, match="known tasks: .*light.*obstacle"):
        ens3_mj.load("swimming")


def test_proximity_curve_matches_manual_table():
    mm = [10, 15, 20, 30, 40, 50, 60]
    readings = calibrate.proximity_curve([4.0, 6.0] + mm + [90.0, 110.0, 150.0], "roadnarrows")
    assert np.all(np.diff(readings) <= 0), readings  # monotone: closer reads higher
    assert readings[0] >= 1000  # saturates near 1023 at contact
    assert readings[-1] == 0  # nothing in range
    table = np.interp(mm, PROX_TABLE_MM, PROX_TABLE_READING)
    assert np.all(np.abs(readings[2:2 + len(mm)] - table) <= 0.15 * table)


def test_light_falls_from_dark_toward_bright_near_lamp():
    readings = calibrate.light_curve([50.0, 100.0, 200.0, 400.0, 900.0, 2000.0])
    assert np.all(np.diff(readings) > 0)
    assert readings[0] < 100 and 450 <= readings[-1] <= 500


def _episode(task: str, arena: dict | None = None, noise: bool = False):
    import dataclasses

    spec = load_spec(task)
    if arena is not None:
        spec = dataclasses.replace(spec, arena=arena)
    model = compile_model(spec)
    return spec, Episode(spec, model, noise=noise, light=True), mujoco.MjData(model)


def test_box_between_lamp_and_sensor_darkens_it():
    lamp = {"pos": [0.3, 0.0], "height": 0.02}
    _, ep, d = _episode("light", {"size": 1.0, "obstacles": [], "lamps": [lamp]})
    ep.place(d, 0.0, 0.0, 0.0)
    lit = ep.light[2]
    box = {"shape": "box", "pos": [0.15, 0.0], "size": [0.02, 0.1], "yaw": 0}
    _, ep2, d2 = _episode("light", {"size": 1.0, "obstacles": [box], "lamps": [lamp]})
    ep2.place(d2, 0.0, 0.0, 0.0)
    assert lit < 400 and ep2.light[2] == 500


def _drive(action, seconds: float):
    spec, ep, d = _episode("light", {"size": 3.0, "obstacles": [], "lamps": []})
    mujoco.mj_resetData(ep.model, d)
    ep.place(d, 0.0, 0.0, 0.0)
    steps = int(round(seconds / spec.robot.control_period))
    for _ in range(int(round(0.5 / spec.robot.control_period))):  # settle to steady state
        ep.step(d, action)
    x0, y0, yaw0 = ep.pose(d)
    for _ in range(steps):
        ep.step(d, action)
    x1, y1, yaw1 = ep.pose(d)
    return spec, math.hypot(x1 - x0, y1 - y0), (yaw1 - yaw0 + math.pi) % (2 * math.pi) - math.pi


def test_equal_commands_drive_straight_expected_distance():
    spec, dist, dyaw = _drive(np.array([1.0, 1.0]), 1.0)
    expected = spec.robot.max_speed * 100 / 12 / 1000  # pulses/10 ms -> m/s (1/12 mm pulses)
    assert abs(dist - expected) <= 0.05 * expected
    assert abs(dyaw) < 0.01


def test_opposite_commands_spin_in_place():
    spec, dist, dyaw = _drive(np.array([-0.5, 0.5]), 0.5)
    rim = 5 * 100 / 12 / 1000  # m/s of each wheel
    expected = 2 * rim / 0.052 * 0.5  # rad in 0.5 s
    assert dist < 0.002
    assert abs(dyaw - expected) <= 0.08 * expected  # soft contacts creep a little


def test_forward_controller_earns_two_per_step_until_collision():
    env = ens3_mj.load("obstacle", seed=3)
    ts = env.reset()
    total, steps = 0.0, 0
    while not ts.last():
        ts = env.step(np.array([1.0, 1.0]))
        total += ts.reward
        steps += 1
    assert env.task.episode.collided  # driving straight, it ends at a wall or obstacle
    assert steps < 5000 and total == pytest.approx(2.0 * steps)


def test_same_seed_same_start_and_readings():
    a, b = ens3_mj.load("light", seed=11), ens3_mj.load("light", seed=11)
    ta, tb = a.reset(), b.reset()
    assert a.task.episode.start_pose == b.task.episode.start_pose
    for _ in range(20):
        ta, tb = a.step(np.array([0.4, 0.7])), b.step(np.array([0.4, 0.7]))
        np.testing.assert_array_equal(ta.observation["proximity"], tb.observation["proximity"])
        np.testing.assert_array_equal(ta.observation["light"], tb.observation["light"])
    c = ens3_mj.load("light", seed=12)
    c.reset()
    assert c.task.episode.start_pose != a.task.episode.start_pose


def test_moving_lamp_moves():
    env = ens3_mj.load("light_moving", seed=0)
    env.reset()
    ep = env.task.episode
    p0 = ep.lamp_positions(env.physics.data.ptr)[0].copy()
    for _ in range(100):
        env.step(np.zeros(2))
    p1 = ep.lamp_positions(env.physics.data.ptr)[0]
    assert np.linalg.norm(p1 - p0) > 0.05
