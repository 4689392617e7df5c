"""User fitness functions (fitness.function: module:name): the composer task and the fast
evaluator give identical scores, a run records the function and runs it in its workers, and
a bad reference or a non-finite value is one line."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml
from test_evaluator import composer_episode, hand_genome, population

from ens3_mj.config import load_spec
from ens3_mj.evaluation import Lockstep, Rollout

MODULE = textwrap.dedent('''
    import numpy as np

    def everything(step):
        """Uses every quantity of a Step, so that each must agree between the paths."""
        x, y, yaw = step.pose[:, 0], step.pose[:, 1], step.pose[:, 2]
        near = np.minimum(step.lamp_distance, 1.0)
        return (step.motors.sum(axis=-1) * (1 - step.proximity.max(axis=-1) / 1023)
                + 0.01 * np.cos(yaw) * x - 0.02 * y + (1 - near) + step.light.min(axis=-1) / 500
                - step.collided + 1e-4 * step.t)

    def nan(step):
        return step.motors[:, 0] * np.nan

    def later_nan(step):
        return np.where(step.t > 20, np.nan, 1.0)

    def wrong_shape(step):
        return 1.0
''')


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "user_fit.py").write_text(MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


@pytest.mark.parametrize(("task", "seed"), [("obstacle", 2), ("light_moving", 1)])
def test_user_fitness_equals_between_composer_and_evaluator(user_module, task, seed):
    overrides = ["steps=200", "fitness.function=user_fit:everything"]
    spec = load_spec(task, overrides)
    genome = hand_genome(spec)
    ref = composer_episode(task, overrides, genome, seed)
    res = Rollout(spec).run(genome, seed, trace=True)
    assert np.array_equal(res.trace["reward"], ref["reward"])
    assert res.fitness == ref["fitness"] and not res.failed
    plain = Rollout(load_spec(task, ["steps=200"])).run(genome, seed)
    assert plain.fitness != res.fitness  # the function, not the built-in term, scored it
    # inside a batch of other genomes, the same score (rows are independent)
    pop = [*population(spec, 5), genome]
    assert Lockstep(spec).run(pop, seed)[-1].fitness == res.fitness


def test_non_finite_value_fails_the_rollout_with_a_warning_naming_it(user_module, caplog):
    spec = load_spec("obstacle", ["steps=60", "fitness.function=user_fit:later_nan"])
    res = Rollout(spec).run(hand_genome(spec), 0)
    assert res.failed and res.steps <= 21
    assert sum("fitness.function=user_fit:later_nan returned a non-finite value"
               in r.getMessage() for r in caplog.records) == 1


@pytest.mark.parametrize(("ref", "words"), [
    ("user_fit", "must be module:function"),
    ("no_such_module_xyz:f", "cannot import no_such_module_xyz"),
    ("user_fit:missing", "has no function 'missing'"),
    ("user_fit:nan", "non-finite"),
    ("user_fit:wrong_shape", "returned shape ()"),
])
def test_bad_function_is_one_line(user_module, ref, words):
    proc = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
                           f"fitness.function={ref}", "generations=1", "population=4",
                           "steps=10", f"out={user_module / 'run'}", "log=none"],
                          capture_output=True, text=True, timeout=120, cwd=user_module)
    assert proc.returncode == 2, proc.stderr[-800:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and "Traceback" not in proc.stderr, lines


def test_run_records_the_function_and_its_workers_use_it(user_module):
    out = user_module / "run"
    cmd = [sys.executable, "-m", "ens3_mj.evolve", "task=obstacle",
           "fitness.function=user_fit:everything", "generations=2", "population=6",
           "steps=40", "log=none", "seed=3"]
    runs = {}
    for workers in (1, 2):
        proc = subprocess.run([*cmd, f"workers={workers}", f"out={out}{workers}"],
                              capture_output=True, text=True, timeout=300, cwd=user_module)
        assert proc.returncode == 0, proc.stderr[-1500:]
        runs[workers] = (out.parent / f"run{workers}" / "history.csv").read_text()
        cfg = yaml.safe_load((out.parent / f"run{workers}" / "config.yaml").read_text())
        assert cfg["fitness"]["function"] == "user_fit:everything"
    assert runs[1] == runs[2]  # the pool's workers import and run the same function
