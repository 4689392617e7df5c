"""The virtual Khepera (MuJoCo behind a real pty) and the transfer commands."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ens3_mj.config import load_spec
from ens3_mj.evolve import main as evolve
from ens3_mj.transfer.check import check, dead_reckoning
from ens3_mj.transfer.protocol import KheperaClient
from ens3_mj.transfer.virtual import virtual_khepera

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def light_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("light") / "run"
    assert evolve(["task=light", "generations=5", "population=8", "steps=200", "workers=1",
                   "log=none", f"out={out}"]) == 0
    return out


def test_virtual_khepera_answers_from_the_simulation():
    with virtual_khepera("obstacle", seed=2, time_scale=1.0) as (path, sim, emu):
        with KheperaClient(path, baud=38400) as k:
            assert k.versions()[0] == "5.02"
            prox = k.read_proximity()
            assert prox.shape == (8,) and prox.max() <= 1023
            light = k.read_light()
            assert 400 <= light.min() and light.max() <= 550  # no lamp in this arena
            k.set_position(0, 0)
            k.set_speeds(8, 8)
            time.sleep(1.0)
            speeds = k.read_speeds()
            left, right = k.read_position()
            k.set_speeds(0, 0)
        assert speeds == (8, 8)
        assert 500 < left < 900 and abs(left - right) < 20  # ~800 pulses in 1 s at 8
        assert emu.last_command() == "D,0,0"
        assert len(sim.path) > 20


def test_sigint_during_run_leaves_robot_stopped(light_run):
    with virtual_khepera("light", seed=1) as (path, sim, emu):
        proc = subprocess.Popen(
            [sys.executable, "-m", "ens3_mj.transfer", "run", f"genome={light_run}",
             "task=light", f"port={path}", "duration=60"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        t0 = time.time()
        while len([c for c in emu.commands() if c.startswith("D")]) < 10:
            assert time.time() - t0 < 60 and proc.poll() is None, proc.stderr.read()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
        time.sleep(0.2)
        assert emu.last_command() == "D,0,0"
        assert sim._speeds == (0, 0)


def test_evolved_light_seeker_keeps_90_percent_on_virtual_khepera(light_run):
    report = check(light_run / "best.json", "light", port="virtual", seed=4, duration=8,
                   baud=38400).to_dict()
    assert report["robot"]["steps"] == report["steps"] == 200
    assert report["robot"]["overruns"] < report["steps"] // 4  # a busy CI machine overruns some
    assert report["fitness_ratio"] >= 0.9, report
    assert report["path_divergence_m"]["mean"] < 0.05
    assert report["virtual"]["odometry_error_m"] < 0.02


def test_dead_reckoning_straight_and_turn():
    odo = np.array([[0, 0], [1200, 1200]])  # 100 mm each wheel
    p = dead_reckoning((0.0, 0.0, 0.0), odo)
    assert np.allclose(p[-1], [0.1, 0.0, 0.0])
    spin = np.array([[0, 0], [-12 * 26 * np.pi / 2, 12 * 26 * np.pi / 2]])  # quarter turn
    assert np.isclose(dead_reckoning((0.0, 0.0, 0.0), spin)[-1, 2], np.pi / 2, atol=1e-6)


@pytest.mark.parametrize("args, message", [
    (["run", "task=light", "port=/dev/null"], "genome=PATH is required"),
    (["run", "genome=/nonexistent.json", "port=x"], "not found"),
    (["check", "genome=x.json", "colour=red"], "unknown key 'colour'"),
    (["fly"], "unknown command 'fly'"),
])
def test_bad_transfer_input_one_line_exit_2(args, message):
    r = subprocess.run([sys.executable, "-m", "ens3_mj.transfer", *args],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], r.stderr


def test_genome_of_other_task_is_refused(light_run):
    r = subprocess.run([sys.executable, "-m", "ens3_mj.transfer", "run",
                        f"genome={light_run}/best.json", "task=obstacle", "port=/dev/null"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "do not match task obstacle" in r.stderr


def test_readings_fitness_ends_f1_at_the_first_saturated_front_reading():
    from ens3_mj.transfer.__main__ import SATURATED, readings_fitness

    prox = np.zeros((6, 8))
    prox[3, 2] = SATURATED  # front sensor saturates at step 3
    prox[5, 7] = SATURATED  # a rear sensor does not count
    terms = np.arange(1.0, 7.0)
    assert readings_fitness(load_spec("obstacle"), terms, prox) == (1 + 2 + 3 + 4, 1)
    assert readings_fitness(load_spec("light"), terms, prox) == (21.0, 1)  # light never ends
