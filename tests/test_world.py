"""The robot's world of issue 11, in real MuJoCo physics: the settled start, the light model
against its own 50 W table, motion noise and latency, and the validation of their keys."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from test_evaluator import hand_genome

from ens3_mj import calibrate
from ens3_mj.config import load_spec
from ens3_mj.episode import Episode, episode_seed, motor_commands
from ens3_mj.errors import UserError
from ens3_mj.evaluation import Rollout, compile_model
from ens3_mj.sensors import LIGHT_TABLE_MM, LIGHT_TABLE_READING

ROOT = Path(__file__).resolve().parents[1]
FLOOR_CONTACT = {"support_front", "support_rear", "wheel_left", "wheel_right"}


def _episode(task: str, overrides: list[str] | None = None):
    spec = load_spec(task, overrides or [])
    model = compile_model(spec)
    return spec, model, mujoco.MjData(model), Episode(spec, model)


def _tilt_deg(ep: Episode, d: mujoco.MjData) -> float:
    w, x, y, z = d.qpos[ep.qpos_adr + 3:ep.qpos_adr + 7]
    pitch = np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))
    roll = np.degrees(np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)))
    return float(max(abs(pitch), abs(roll)))


def _robot_floor_geoms(model: mujoco.MjModel, d: mujoco.MjData) -> set[str]:
    out = set()
    for c in d.contact[:d.ncon]:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in (c.geom1, c.geom2)]
        if "floor" in names:
            out |= {n.split("/")[-1] for n in names if n != "floor"}
    return out


# -- a settled start ------------------------------------------------------------------------

@pytest.mark.parametrize("task", ["obstacle", "light"])
def test_robot_starts_at_rest_on_wheels_and_supports(task):
    spec, model, d, ep = _episode(task)
    for seed in (0, 1, 2):
        mujoco.mj_resetData(model, d)
        ep.reset(d, episode_seed(seed))
        z = [d.qpos[ep.qpos_adr + 2]]
        for _ in range(100):  # 4 s standing still
            ep.step(d, np.zeros(2))
            z.append(d.qpos[ep.qpos_adr + 2])
        assert max(z) - min(z) < 0.5e-3  # the issue: dropped 2.9 mm
        assert _robot_floor_geoms(model, d) == FLOOR_CONTACT
        assert _tilt_deg(ep, d) < 0.1


@pytest.mark.parametrize("moves", [
    [(1, 1)] * 40,  # full-speed start
    [(-1, -1)] * 25,  # full speed backwards
    [(1, 1)] * 20 + [(-1, -1)] * 20,  # full-speed reversal
    [(1, -1)] * 20 + [(-1, 1)] * 20,  # spin, then the other way
    [(1, 0.2)] * 30 + [(0, 0)] * 5 + [(1, 1)] * 10,  # curve, stop, start
], ids=["start", "backwards", "reversal", "spin", "curve-stop-start"])
def test_driving_touches_the_floor_with_wheels_and_supports_only(moves):
    spec, model, d, ep = _episode("light", ["robot.noise.motor=0.1"])
    mujoco.mj_resetData(model, d)
    ep.reset(d, episode_seed(4))
    seen, tilt = set(), 0.0
    for u in moves:
        ep.step(d, np.array(u, dtype=float))
        seen |= _robot_floor_geoms(model, d)
        tilt = max(tilt, _tilt_deg(ep, d))
    assert seen == FLOOR_CONTACT  # never the chassis
    assert tilt < 1.0  # the issue: a full-speed start pitched it 5.5 degrees


# -- the light model -------------------------------------------------------------------------

def test_overhead_lamp_reproduces_the_50w_table():
    mm = [100.0, 150.0, 200.0, 300.0, 400.0, 550.0, 750.0]
    table = np.interp(mm, LIGHT_TABLE_MM, LIGHT_TABLE_READING)
    got = calibrate.light_overhead_curve(mm, sensor=None)  # (distances, 8 sensors)
    for s in range(8):
        assert np.all(np.abs(got[:, s] - table) <= 0.25 * table), (s, got[:, s], table)
    assert np.all(np.diff(got[:, 2]) > 0)  # higher lamp, darker


def test_in_plane_calibration_is_unchanged():
    mm = [75.0, 100.0, 200.0, 400.0, 750.0]
    assert np.array_equal(calibrate.light_curve(mm), np.interp(mm, LIGHT_TABLE_MM,
                                                               LIGHT_TABLE_READING))


@pytest.mark.parametrize("bearing", [0, 45, 90, 135, 180, -60])
def test_light_gets_brighter_as_the_lamp_gets_closer(bearing):
    """Lamp 40 mm high (the light tasks), at a bearing from the heading, from 40 mm (the robot's
    rim meets the bulb) to 400 mm: the brightest sensor reads lower (brighter) the closer."""
    spec, model, d, _ = _episode("light")
    ep = Episode(spec, model, noise=False)
    lamp = np.array(spec.arena["lamps"][0]["pos"])
    r = np.array([0.04, 0.045, 0.05, 0.06, 0.08, 0.1, 0.12, 0.15, 0.2, 0.3, 0.4])
    best = []
    for dist in r:
        b = np.radians(bearing)
        x, y = lamp - dist * np.array([np.cos(b), np.sin(b)])
        ep.place(d, float(x), float(y), 0.0)
        best.append(ep.light.min())
    assert np.all(np.diff(best) >= 0), best  # (readings are whole numbers)
    assert best[0] < 160 and best[-1] > 250  # (no sensor looks at 135 degrees: 150 there)


def test_cli_overhead_prints_distance_and_reading():
    r = subprocess.run([sys.executable, "-m", "ens3_mj.calibrate", "sensor=light",
                        "geometry=overhead"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "distance_mm,reading"
    rows = dict(tuple(map(int, line.split(","))) for line in lines[1:])
    assert abs(rows[200] - 250) <= 0.25 * 250 and abs(rows[750] - 425) <= 0.25 * 425
    bad = subprocess.run([sys.executable, "-m", "ens3_mj.calibrate", "sensor=proximity",
                          "geometry=overhead"], cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


# -- motion noise and latency ----------------------------------------------------------------

def test_motor_commands_follow_the_papers_factors():
    rng = np.random.default_rng(0)
    noise = rng.uniform(-1, 1, (20000, 3))
    speed = np.tile([10.0, 10.0], (20000, 1))
    out = motor_commands(speed, noise, 0.1)
    mean = out.mean(axis=1)
    assert 9.0 <= mean.min() and mean.max() <= 11.0  # translation x (0.9 .. 1.1)
    spin = motor_commands(np.tile([-10.0, 10.0], (20000, 1)), noise, 0.1)
    rot = (spin[:, 1] - spin[:, 0]) / 20.0  # per-wheel factors, then rotation x (0.95 .. 1.05)
    assert 0.9 * 0.95 - 1e-9 <= rot.min() and rot.max() <= 1.1 * 1.05 + 1e-9
    assert motor_commands(speed, None, 0.1) is speed


def test_motor_noise_is_drawn_from_the_seed_and_changes_the_path():
    spec = load_spec("light", ["steps=150"])
    g = hand_genome(spec)
    noisy = Rollout(spec).run(g, 3, trace=True)
    again = Rollout(spec).run(g, 3, trace=True)
    assert np.array_equal(noisy.trace["pose"], again.trace["pose"])  # same seed, same draws
    ctrl = noisy.trace["wheel_ctrl"]
    assert not np.array_equal(ctrl, np.rint(ctrl))  # the commanded integers, scaled each step
    off = Rollout(load_spec("light", ["steps=150", "robot.noise.motor=0"])).run(g, 3, trace=True)
    assert np.array_equal(off.trace["wheel_ctrl"], np.rint(off.trace["wheel_ctrl"]))
    assert not np.array_equal(off.trace["pose"], noisy.trace["pose"])
    # the motion-noise stream is separate: start pose and sensor noise draws are unchanged
    ep_on = Episode(spec, compile_model(spec))
    spec_off = load_spec("light", ["steps=150", "robot.noise.motor=0"])
    ep_off = Episode(spec_off, compile_model(spec_off))
    a, b = ep_on.draws(11), ep_off.draws(11)
    assert a.start_pose == b.start_pose and np.array_equal(a.prox_noise, b.prox_noise)
    assert a.motor_noise.shape == (150, 3) and b.motor_noise is None


def test_latency_delays_what_the_network_sees():
    spec0 = load_spec("light", ["steps=120", "robot.latency_steps=0", "robot.noise.motor=0"])
    spec2 = dataclasses.replace(spec0, robot=dataclasses.replace(spec0.robot, latency_steps=2))
    model = compile_model(spec0)
    d = mujoco.MjData(model)
    ep = Episode(spec2, model)
    mujoco.mj_resetData(model, d)
    ep.reset(d, episode_seed(1))
    fresh = [ep.proximity.copy()]
    for t in range(30):
        ep.step(d, np.array([1.0, 0.6]))
        fresh.append(ep.proximity.copy())
        assert np.array_equal(ep.observed_proximity, fresh[max(0, t + 1 - 2)])
    g = hand_genome(spec0)
    r0 = Rollout(spec0).run(g, 1, trace=True)
    r2 = Rollout(spec2).run(g, 1, trace=True)
    assert not np.array_equal(r0.trace["pose"], r2.trace["pose"])


def test_defaults_are_the_papers_and_the_serial_links():
    spec = load_spec("light")
    assert spec.robot.noise["motor"] == pytest.approx(0.1)
    assert spec.robot.latency_steps == 1
    from ens3_mj.config import compose

    for task in ("obstacle", "light", "light_moving", "light_two"):
        assert compose(task).variation.evolve_bias is False


# -- validation ------------------------------------------------------------------------------

@pytest.mark.parametrize(("override", "key"), [
    ("robot.noise.motor=-0.1", "robot.noise.motor"),
    ("robot.noise.motor=nan", "robot.noise.motor"),
    ("robot.noise.motor=1.5", "robot.noise.motor"),
    ("robot.latency_steps=-1", "robot.latency_steps"),
    ("robot.latency_steps=1.5", "robot.latency_steps"),
    ("robot.latency_steps=two", "robot.latency_steps"),
])
def test_bad_world_keys_are_refused(override, key):
    with pytest.raises(UserError, match=key.replace(".", r"\.")):
        load_spec("light", [override])


def test_bad_latency_on_the_command_line_is_one_line_exit_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", "task=light",
                        "robot.latency_steps=-2", f"out={tmp_path / 'run'}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "robot.latency_steps" in lines[0], r.stderr
    assert not (tmp_path / "run").exists()


def test_serial_link_latency_is_zero_or_one_control_period():
    """The measurement behind the default robot.latency_steps = 1 (docs/transfer.md)."""
    from ens3_mj.transfer.latency import reading_age

    ages = reading_age("light", baud=38400, trials=3, steps=12)
    assert sum(ages.values()) == 3 * 10
    assert set(ages) <= {0, 1, 2}  # 2 only when a loaded machine makes the loop overrun


def test_composer_task_refuses_non_finite_actions():
    # the composer path (ens3_mj.load) stops a NaN action before MuJoCo's controls, as the
    # lockstep evaluator fails such a rollout (issue 14)
    import ens3_mj

    env = ens3_mj.load("obstacle", seed=0)
    env.reset()
    env.step([0.5, 0.5])
    with pytest.raises(ValueError, match="non-finite motor signals"):
        env.step([float("nan"), 0.5])


def test_calibrate_plot_to_an_unwritable_path_is_one_user_error(tmp_path):
    from ens3_mj.calibrate import main as calibrate
    from ens3_mj.errors import UserError

    with pytest.raises(UserError, match="cannot write it"):
        calibrate([f"plot={tmp_path / 'missing' / 'x.png'}", "robots=2"])
