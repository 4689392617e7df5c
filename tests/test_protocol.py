"""The evaluation protocol (issue 23): K episodes per evaluation and a validated winner, from
real rollouts: each of the K episodes equals the composer task's episode, the histories do not
depend on the worker count or on a resume, and best.json is the best by validation score."""

from __future__ import annotations

import json
import statistics
import subprocess
import sys

import pytest
from test_evaluator import composer_episode, population

from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.evaluation import LocalEvaluator, PoolEvaluator
from ens3_mj.evaluation.protocol import (
    VALIDATION_BASE,
    Episodes,
    Validator,
    training_seeds,
    validation_seeds,
)
from ens3_mj.evolve import main
from ens3_mj.rundir import RunDir

SMALL = ["task=obstacle", "population=8", "steps=120", "log=none"]


def test_seeds_common_disjoint_and_the_paper_for_k_1():
    assert training_seeds(123, 1) == [123]  # K = 1: the generation's own episode, as before
    k3 = training_seeds(123, 3)
    assert k3[0] == 123 and len(set(k3)) == 3 and k3 == training_seeds(123, 3)
    assert training_seeds(124, 3)[1:] != k3[1:]
    val = validation_seeds(10)
    assert val == validation_seeds(10) and min(val) == VALIDATION_BASE
    assert all(s < 2**31 - 1 for s in k3) and all(2**31 - 1 < s < 2**32 for s in val)


@pytest.mark.parametrize("how", ["mean", "min", "median"])
def test_k_episodes_are_the_single_episodes_aggregated(how):
    spec = load_spec("obstacle", ["steps=120"])
    pop = population(spec, 4)
    local = LocalEvaluator(spec)
    seeds = training_seeds(7, 3)
    single = [local.evaluate(pop, s) for s in seeds]  # one seed per call: the plain path
    agg = {"mean": statistics.fmean, "min": min, "median": statistics.median}[how]
    got = Episodes(local, 3, how).evaluate(pop, 7)  # mixed seeds in one batch
    for i, r in enumerate(got):
        eps = [single[k][i] for k in range(3)]
        assert r.fitness == agg([e.fitness for e in eps])
        assert r.steps == sum(e.steps for e in eps)
        assert r.collided == any(e.collided for e in eps)


def test_an_episode_beyond_the_first_is_the_composer_tasks_episode():
    spec = load_spec("obstacle", ["steps=150"])
    g = population(spec, 3)[2]
    seed = training_seeds(11, 3)[2]
    mixed = Episodes(LocalEvaluator(spec), 3).score([g], training_seeds(11, 3), "min")
    direct = LocalEvaluator(spec).evaluate([g], seed)[0]
    composer = composer_episode("obstacle", ["steps=150"], g, seed)
    assert direct.fitness == composer["fitness"]
    assert mixed[0].fitness == min(r.fitness for r in LocalEvaluator(spec).evaluate(
        [g, g, g], training_seeds(11, 3)))


def test_the_k_episodes_run_across_the_workers():
    spec = load_spec("obstacle", ["steps=80"])
    pop = population(spec, 3)
    pool = PoolEvaluator(spec, workers=2)
    try:
        assert Episodes(pool, 3).evaluate(pop, 5) == Episodes(LocalEvaluator(spec), 3
                                                                ).evaluate(pop, 5)
        assert len(pool._pool) == 2
    finally:
        pool.close()


def test_validator_scores_the_top_on_fixed_episodes_and_caches_them():
    spec = load_spec("obstacle", ["steps=100"])
    pop = population(spec, 5)
    ep = Episodes(LocalEvaluator(spec))
    v = Validator(ep, 4, top=3)
    fitness = [5.0, 9.0, 1.0, 7.0, 3.0]
    got = v.pick(pop, fitness)
    assert [i for i, _ in got.candidates] == [1, 3, 0]  # the top 3 by training fitness
    direct = {i: statistics.fmean(r.fitness for r in LocalEvaluator(spec).evaluate(
        [pop[i]] * 4, validation_seeds(4))) for i in (1, 3, 0)}
    assert dict(got.candidates) == direct
    assert got.fitness == max(direct.values()) and got.index == max(direct, key=direct.get)
    assert v.runs == 12
    v.pick(pop, fitness)
    assert v.runs == 12  # unchanged genomes are not run again


def test_run_with_episodes_and_validation_is_deterministic_and_resumes(tmp_path):
    args = [*SMALL, "episodes=2", "episodes_aggregate=min", "validation.episodes=3",
            "validation.top=2"]
    assert main([*args, "generations=3", "workers=1", f"out={tmp_path / 'w1'}"]) == 0
    assert main([*args, "generations=3", "workers=2", f"out={tmp_path / 'w2'}"]) == 0
    assert main([*args, "generations=1", "workers=1", f"out={tmp_path / 'part'}"]) == 0
    assert main([f"resume={tmp_path / 'part'}", "generations=3"]) == 0
    ref = (tmp_path / "w1" / "history.csv").read_bytes()
    for d in ("w2", "part"):
        assert (tmp_path / d / "history.csv").read_bytes() == ref, d
    for name in ("best.json", "best_train.json"):
        a, b = (json.loads((tmp_path / d / name).read_text()) for d in ("w1", "part"))
        a["meta"].pop("run_id"), b["meta"].pop("run_id")
        assert a == b, name
    rd = RunDir(tmp_path / "w1")
    rows = rd.read_history()
    assert all(r.evaluations == 2 * r.population for r in rows)  # K episodes each
    # best.json: the best by validation score, re-measured here from the fixed episodes
    best = json.loads(rd.best_file.read_text())
    assert best["meta"]["selected_by"] == "validation"
    assert best["meta"]["fitness"] == max(r.val_fitness for r in rows)
    g = Genome.load(rd.best_file)
    spec = load_spec("obstacle", ["steps=120"])
    val = LocalEvaluator(spec).evaluate([g] * 3, validation_seeds(3))
    assert best["meta"]["fitness"] == statistics.fmean(r.fitness for r in val)
    # best_train.json: the training maximum, labelled so
    train = json.loads(rd.best_train_file.read_text())
    assert train["meta"]["fitness"] == max(r.best_fitness for r in rows)
    assert train["meta"]["selected_by"].startswith("training")
    cfg = rd.load_config()
    assert (cfg["episodes"], cfg["episodes_aggregate"], cfg["validation"]) == (
        2, "min", {"episodes": 3, "top": 2})


def test_validation_off_is_the_papers_pick(tmp_path):
    out = tmp_path / "run"
    assert main([*SMALL, "generations=2", "workers=1", "validation.episodes=0",
                 f"out={out}"]) == 0
    rd = RunDir(out)
    rows = rd.read_history()
    assert all(r.val_fitness is None for r in rows)
    assert json.loads(rd.best_file.read_text())["meta"]["fitness"] == max(
        r.best_fitness for r in rows)
    assert not rd.best_train_file.exists()


@pytest.mark.parametrize("arg, words", [
    ("episodes=0", "episodes"), ("episodes=1000", "episodes"),
    ("episodes_aggregate=mode", "episodes_aggregate"), ("validation.top=0", "validation.top"),
    ("validation.episodes=-1", "validation.episodes")])
def test_bad_protocol_keys_are_one_line(tmp_path, arg, words):
    r = subprocess.run([sys.executable, "-m", "ens3_mj.evolve", *SMALL, arg,
                        f"out={tmp_path / 'x'}"], capture_output=True, text=True, timeout=60)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and words in lines[0], r.stderr
    assert not (tmp_path / "x" / "checkpoint.json").exists()
