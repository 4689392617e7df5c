"""The bench's same-work limit: the evaluator's own wheel commands, replayed open loop in C
(`mujoco.rollout` on `sensing_model`), give the evaluator's trajectories and readings bit for
bit, so the limit does the evaluator's work and nothing else; and the shipped population is
a real one."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from ens3_mj import bench
from ens3_mj.config import load_spec
from ens3_mj.episode import Episode, episode_seed
from ens3_mj.evaluation import compile_model


@pytest.mark.parametrize("task", bench.TASKS)
def test_open_loop_replay_reproduces_the_evaluator(task):
    """Also the exactness of the ray culling: the replay casts the rays in every step, the
    evaluator skipped them where nothing was in range (most of the light world's steps),
    and the readings are the same."""
    spec = load_spec(task, ["steps=250"])
    pop, made_by = bench.bench_population(task=task)
    assert len(pop) == 50 and "ens3_mj.evolve" in made_by and f"task={task}" in made_by
    genomes = pop[::6]  # early and late generations, and members of the final population
    model = compile_model(spec)
    recorded, cast = bench.record_controls(spec, model, genomes, seed=3)
    if task == "obstacle":
        assert any(len(r.ctrl) < spec.steps for r in recorded)  # some end at a collision
    else:
        assert cast < 0.5  # the casts were skipped on most steps
    moving = np.concatenate([r.ctrl for r in recorded])
    assert np.mean(np.all(moving == 0.0, axis=1)) < 0.5  # not a population standing still
    sensing = bench.sensing_model(model)
    _, one = bench.replay(sensing, recorded, spec.substeps, threads=1)
    _, two = bench.replay(sensing, recorded, spec.substeps, threads=2)
    ep = Episode(spec, model)
    gain, offset = ep.prox_tables(ep.draws(episode_seed(3)))
    n_sub = spec.substeps
    for rec, (states, sensordata), (states2, _) in zip(recorded, one, two, strict=True):
        n = len(rec.ctrl)
        assert states.shape[1] == n * n_sub
        assert np.array_equal(states, states2)  # threads change nothing
        # every control step's pose, bit for bit
        poses = bench.replay_poses(sensing, states[0, n_sub - 1::n_sub])
        assert np.array_equal(poses, rec.trace["pose"][1:])
        # the casts of each control step's first physics step are at the pose the evaluator
        # sensed (p(0)..p(n-1)) and give its proximity readings through the same noise tables
        rays = sensordata[0, ::n_sub, ep.sensors._ray_slice]
        prox = ep.ir.readings(rays, gain[:n], offset[:n])
        assert np.array_equal(prox, rec.trace["proximity"][:n])
    assert bench.limit_time(model, sensing, recorded, n_sub, clock=time.thread_time,
                            cast=cast) > 0


def test_bench_quick_runs_and_ends_with_the_ratios(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ens3_mj.bench", "quick=true", "steps=150",
                           "population=12", "composer_steps=300"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    assert lines[-2].startswith("ratios obstacle: evaluator/limit=")
    assert lines[-1].startswith("ratios light: evaluator/limit=")
    assert lines[-3].startswith("cpu: ") and "free parallelism" in lines[-3]
    assert sum("reproduces its poses bit for bit: True" in ln for ln in lines) == 2
    for line in lines[-2:]:
        r = float(line.split("evaluator/limit=")[1].split()[0])
        assert 0.05 < r < 1.5  # the evaluator does the C work plus its Python: never far above
        assert float(line.split("scaling=")[1].split()[0]) > 0


def test_bench_bad_argument_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "ens3_mj.bench", "steps=many"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "steps" in proc.stderr
