"""The IR proximity models (robot.ir_model) on real MuJoCo ray casts, against their data.

measured: the band of drawn robots against the measured Khepera II medians, its floor and
range, its per-episode draws; roadnarrows and ksim: their tables; the virtual twin: the
measured day's own curves; calibrate's CLI; bad keys end in one line and exit 2.
"""

from __future__ import annotations

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

import ens3_mj
from ens3_mj import calibrate
from ens3_mj.config import load_spec
from ens3_mj.episode import Episode
from ens3_mj.errors import UserError
from ens3_mj.evaluation import compile_model
from ens3_mj.irdata import DISTANCES_MM, analyse, measured_curves
from ens3_mj.sensors import (
    KSIM_SAMPLES,
    KSIM_UNIT_MM,
    MEASURED_A,
    MEASURED_D0,
    MEASURED_IR_DEFAULTS,
    MEASURED_LAM,
    PROX_TABLE_MM,
    PROX_TABLE_READING,
    TwinIr,
)


def test_constants_are_what_the_data_give():
    """The model's numbers in sensors.py are irdata.analyse's fit and spreads, rounded."""
    a = analyse()
    assert (a.a, a.d0, a.lam) == pytest.approx((MEASURED_A, MEASURED_D0, MEASURED_LAM), rel=2e-3)
    assert a.fit_rms < 1.0 and a.fit_max < 2.0
    p = MEASURED_IR_DEFAULTS
    assert p["floor_median"] == round(a.floor_median)
    assert (p["floor_sd_sensor"], p["floor_sd_day"], p["floor_sd_sensor_day"]) == tuple(
        round(v, 2) for v in a.floor_sd)
    assert (p["gain_sd_sensor"], p["gain_sd_day"], p["gain_sd_sensor_day"]) == tuple(
        round(v, 2) for v in a.gain_sd)
    assert p["noise_sd"] == round(a.tail_sd) and p["noise_rel"] >= a.rel_residual_10mm
    assert p["noise_sd"] < a.day_scatter[1:].min()  # below the day-to-day scatter


def test_measured_band_matches_real_medians():
    """p50 over drawn robots x 8 sensors within +-25 % of the real medians 270/150/105 at
    10/20/30 mm, and the real medians lie inside the model's p05..p95 band at 0..90 mm."""
    band = calibrate.proximity_band(100, list(DISTANCES_MM))
    for mm, real in ((10, 270), (20, 150), (30, 105)):
        p50 = band[mm // 10, 1]
        assert abs(p50 - real) <= 0.25 * real, (mm, p50)
    med = analyse().median_curve
    assert np.all(band[:, 0] <= med) and np.all(med <= band[:, 2])
    assert np.all(np.diff(band[:, 1]) <= 0)


def test_measured_nominal_reaches_its_floor_by_60_mm():
    floor = MEASURED_IR_DEFAULTS["floor_median"]
    sd = MEASURED_IR_DEFAULTS["noise_sd"]
    r = calibrate.proximity_curve([10.0, 30.0, 50.0, 60.0, 90.0, 99.0, 105.0, 150.0])
    assert r[0] > floor + 150 and r[1] > floor + 25  # well above the floor up close
    assert r[2] - floor <= 2 * sd and r[3] - floor <= sd + 0.5  # within noise by 50-60 mm
    assert r[-3] - floor <= 1 and r[-2] == r[-1] == floor  # nothing beyond the 100 mm range


def _draws(seed: int, task: str = "obstacle", overrides: list[str] | None = None):
    spec = load_spec(task, overrides)
    ep = Episode(spec, compile_model(spec))
    return ep.draws(seed).ir_params


def test_heterogeneity_is_drawn_per_episode_seed():
    a, a2, b = _draws(5), _draws(5), _draws(6)
    assert np.array_equal(a.gain, a2.gain) and np.array_equal(a.floor, a2.floor)
    assert not np.array_equal(a.gain, b.gain) and not np.array_equal(a.floor, b.floor)
    # across many episodes the spread is the configured one (sensor + day + sensor-by-day)
    spec = load_spec("obstacle")
    ep = Episode(spec, compile_model(spec))
    drawn = [ep.draw_ir(s) for s in range(400)]
    logg = np.log([d.gain for d in drawn])
    floors = np.array([d.floor for d in drawn])
    p = MEASURED_IR_DEFAULTS
    sd_g = math.sqrt(p["gain_sd_sensor"] ** 2 + p["gain_sd_day"] ** 2
                     + p["gain_sd_sensor_day"] ** 2)
    assert logg.std() == pytest.approx(sd_g, rel=0.1)
    assert np.median(floors) == pytest.approx(p["floor_median"], rel=0.1)
    # the spread of floors is the measured one (p05 / p95 of the 24 measured floors: 31 / 141)
    lo, hi = np.percentile(floors, [5, 95])
    assert 20 < lo < 40 and 120 < hi < 170
    # the day term moves all 8 sensors of a robot together: gains correlate across sensors
    c = np.corrcoef(logg.T)
    assert np.mean(c[np.triu_indices(8, 1)]) > 0.3
    # the environment exposes the episode's parameters, and a replay of the seed repeats them
    env = ens3_mj.load("obstacle", seed=2)
    env.reset()
    first = env.task.episode.ir_params
    env2 = ens3_mj.load("obstacle", seed=2)
    env2.reset()
    assert env2.task.episode.ir_params == first and first["model"] == "measured"
    assert len(first["gain"]) == len(first["floor"]) == 8
    noiseless = Episode(spec, compile_model(spec), noise=False).draws(5).ir_params
    assert np.all(noiseless.gain == 1.0) and np.all(noiseless.floor == p["floor_median"])


def test_roadnarrows_reproduces_its_table():
    mm = [8.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0]
    r = calibrate.proximity_curve(mm, "roadnarrows")
    assert np.array_equal(r, np.interp(mm, PROX_TABLE_MM, PROX_TABLE_READING))


def ksim_flat_wall(d_mm: float) -> float:
    """KSim's reading for a flat wall `d_mm` ahead, from its sample table alone: a sample is
    behind the wall when its forward offset is at least d; each ray is worth its first one."""
    total = 0.0
    for offsets, values in KSIM_SAMPLES.values():
        for (_, fwd), v in zip(offsets, values, strict=True):
            if fwd * KSIM_UNIT_MM >= d_mm:
                total += v
                break
    return min(total, 1023.0)


def test_ksim_reproduces_its_table():
    mm = [1.0, 3.0, 6.0, 9.0, 14.0, 18.0, 22.0, 25.0, 28.0, 31.0, 35.0, 38.0, 42.0, 45.0,
          50.0, 55.0, 57.0, 59.0, 70.0]  # away from the sample distances (ties are float luck)
    got = calibrate.proximity_curve(mm, "ksim")
    want = [ksim_flat_wall(d) for d in mm]
    assert list(got) == want
    assert want[9] == 770 and want[-4] == 40 and want[-1] == 0  # 650 + 2 x 60, then 40, then 0
    band = calibrate.proximity_band(30, [31.0, 45.0, 70.0], "ksim")
    assert 0.9 * 770 <= band[0, 0] <= 770 <= band[0, 2] <= 1.1 * 770  # +-10 %
    assert band[2, 0] >= 0 and band[2, 2] <= 6  # nothing in range: Rnd(7)


def test_twin_reads_the_measured_days_curves():
    ep, data = calibrate._wall_episode("measured", noise=False)
    for day, table in measured_curves().items():
        twin = Episode(ep.spec, ep.model, noise=False, light=False, ir=TwinIr(day))
        poses = calibrate._facing_poses(twin, data, list(DISTANCES_MM))
        got = np.zeros_like(table)
        for s in range(8):
            for j, pose in enumerate(poses[s]):
                twin.place(data, *pose)
                got[s, j] = twin.proximity[s]
        assert np.array_equal(got, table), day
    with pytest.raises(ValueError, match="measured days"):
        TwinIr(7)


def test_virtual_twin_differs_from_the_model():
    from ens3_mj.transfer.sim_robot import SimRobot
    from ens3_mj.transfer.virtual import twin_day

    spec = load_spec("obstacle")
    model_robot = SimRobot(spec, seed=4, noise=False, max_seconds=1.0)
    twin = SimRobot(spec, seed=4, noise=False, max_seconds=1.0, twin_day=3)
    assert model_robot.episode.pose(model_robot.data) == twin.episode.pose(twin.data)
    assert twin.episode.ir.name == "twin"
    assert not np.array_equal(model_robot.read_proximity(), twin.read_proximity())
    assert twin_day({"robot": "measured"}) == 3 and twin_day({}) is None
    for bad in ({"robot": "measured", "day": "7"}, {"robot": "real"}, {"day": "3"}):
        with pytest.raises(UserError):
            twin_day(bad)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300)


def test_calibrate_cli_prints_the_band_and_the_nominal_curve():
    r = _cli("-m", "ens3_mj.calibrate", "sensor=proximity", "robots=20")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "distance_mm,p05,p50,p95" and len(lines) == 11
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert list(rows[:, 0]) == list(range(0, 91, 10))
    assert np.all(rows[:, 1] <= rows[:, 2]) and np.all(rows[:, 2] <= rows[:, 3])
    r = _cli("-m", "ens3_mj.calibrate", "sensor=proximity")
    assert r.returncode == 0 and r.stdout.splitlines()[0] == "distance_mm,reading"
    r = _cli("-m", "ens3_mj.calibrate", "sensor=proximity", "ir_model=lidar")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(("override", "names"), [
    ("robot.ir_model=sonar", "robot.ir_model"),
    ("robot.ir.noise_sd=-1", "robot.ir.noise_sd"),
    ("robot.ir.gain_sd_day=nan", "robot.ir.gain_sd_day"),
    ("+robot.ir.gian_sd_day=0.1", "robot.ir.gian_sd_day"),
    ("robot.noise.proximity=-0.1", "robot.noise.proximity"),
])
def test_bad_ir_keys_end_in_one_line(override, names):
    with pytest.raises(UserError, match=names.replace(".", r"\.")):
        load_spec("obstacle", [override])
    if override.startswith("robot.ir_model"):
        r = _cli("-m", "ens3_mj.evolve", "task=obstacle", override, "generations=1")
        assert r.returncode == 2, r.stderr
        err = r.stderr.strip().splitlines()
        assert len(err) == 1 and "robot.ir_model" in err[0] and "measured" in err[0]
        assert "Traceback" not in r.stderr


def test_a_config_from_before_ir_model_keeps_the_table_model():
    """A run's config.yaml written before robot.ir_model existed was evolved with the
    roadnarrows table: replaying or resuming it must not switch models."""
    from ens3_mj.config import TaskSpec, compose, to_dict

    cfg = to_dict(compose("obstacle"))
    assert TaskSpec.from_config(cfg).robot.ir_model == "measured"
    old = dict(cfg, robot={k: v for k, v in cfg["robot"].items() if k not in ("ir_model", "ir")})
    assert TaskSpec.from_config(old).robot.ir_model == "roadnarrows"


def test_ksim_and_measured_cast_their_own_rays():
    for name, k in (("measured", 5), ("roadnarrows", 5), ("ksim", 9)):
        spec = load_spec("obstacle", [f"robot.ir_model={name}"])
        model = compile_model(spec)
        assert Episode(spec, model).sensors.rays_per_sensor == k
        assert model.nsensor >= 8 * k
        d = mujoco.MjData(model)
        assert d.sensordata.shape[0] == model.nsensordata


def test_the_readings_c_functions_equal_np_interp_and_np_clip():
    """The batch readings call the C functions behind np.interp and np.clip (issue 13): the
    same numbers, bit for bit, on the tables, beyond them, at their knots and for -0.0/NaN."""
    from ens3_mj import sensors

    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-5.0, 130.0, 4000), sensors._MEAS_GRID_MM, [-1000.0, np.nan]])
    for xp, fp, left, right in ((sensors._MEAS_GRID_MM, sensors._MEAS_GRID_R, 0.0, 0.0),
                                (sensors.PROX_TABLE_MM, sensors.PROX_TABLE_READING, 0.0, None)):
        want = np.interp(x, xp, fp, left=left, right=right)
        got = sensors._interp(x, xp, fp, left, right)
        assert np.array_equal(want.view(np.int64), got.view(np.int64))
    v = np.concatenate([rng.uniform(-50.0, 1100.0, 4000), [-0.0, 0.0, np.nan, 1023.0, 2e9]])
    want = np.clip(v, 0.0, sensors.PROX_MAX)
    got = sensors._clip(v.copy(), 0.0, sensors.PROX_MAX, out=None)
    assert np.array_equal(want.view(np.int64), got.view(np.int64))
