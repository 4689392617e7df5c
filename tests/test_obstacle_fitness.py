"""The obstacle task's fitness section (issue 23): the paper's F1 stays exact, and the variants
(straight, fm) score alike in the composer task, both physics paths of the fast evaluator and
the transfer check, on real rollouts; the windowed turning term closes the flipping exploit."""

from __future__ import annotations

import numpy as np
import pytest
from test_evaluator import composer_episode, population

import ens3_mj.evaluation.engine as engine_mod
from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.evaluation import LocalEvaluator, Rollout
from ens3_mj.transfer.check import step_fitness

OUTPUTS = ["motor_left", "motor_right"]
CASES = [
    ["fitness.variant=straight", "fitness.beta=0.7"],
    ["fitness.variant=fm", "fitness.window=7"],
    # the split order (no latency) and the variant's window of 1 (per step)
    ["fitness.variant=fm", "fitness.window=1", "robot.latency_steps=0"],
]


@pytest.mark.parametrize("variant", CASES)
def test_variant_equals_the_composer_task(variant):
    over = ["steps=250", *variant]
    spec = load_spec("obstacle", over)
    pop = population(spec, 3)
    seed = 5
    res = Rollout(spec).run_starts(pop[1], [seed], trace=True)[0]
    ref = composer_episode("obstacle", over, pop[1], seed)
    assert np.array_equal(res.trace["reward"], ref["reward"])
    assert res.fitness == ref["fitness"]
    # the whole population in one batch (other genomes beside it) gives the same numbers
    assert LocalEvaluator(spec).evaluate(pop, seed)[1].fitness == ref["fitness"]
    # the transfer check scores a trace with the same terms
    prox = res.trace["proximity"][:-1]  # the readings each step began with
    terms = step_fitness(spec, res.trace["motors"], res.trace["light"][1:], prox)
    assert np.array_equal(terms, res.trace["reward"])


def test_variant_on_the_batch_path_equals_the_loop(monkeypatch):
    over = ["steps=200", "fitness.variant=fm"]
    spec = load_spec("obstacle", over)
    pop = population(spec, 5)
    loop = LocalEvaluator(spec).evaluate(pop, 9)
    monkeypatch.setattr(engine_mod, "BATCH_MIN", 1)  # every step through mujoco.batch.Batch
    batch = LocalEvaluator(spec).evaluate(pop, 9)
    assert batch == loop
    assert {r.fitness for r in loop} != {loop[0].fitness}  # the genomes differ


def test_f1_is_the_paper_whatever_the_variants_keys():
    a = load_spec("obstacle", ["steps=200"])
    b = load_spec("obstacle", ["steps=200", "fitness.beta=5", "fitness.window=3"])
    pop = population(a, 4)
    assert LocalEvaluator(a).evaluate(pop, 2) == LocalEvaluator(b).evaluate(pop, 2)
    res = Rollout(a).run(pop[0], 2, trace=True)
    m = res.trace["motors"]
    assert np.array_equal(res.trace["reward"], m[:, 0] + m[:, 1])  # F1 = M0 + M1 per step


def _biased(spec, left: float, right: float, right_loop: float = 0.0) -> Genome:
    g = Genome.initial(spec.input_labels, OUTPUTS)
    n = len(spec.input_labels)
    g.bias = {n: left, n + 1: right}
    if right_loop:
        g.synapses[(n + 1, n + 1)] = right_loop  # o(t+1) = tanh(b + w o(t)): flips each step
    return g


def _per_step(spec, genome: Genome) -> tuple[float, np.ndarray]:
    res = Rollout(spec).run(genome, 3, trace=True)
    return float(np.mean(res.trace["reward"])), res.trace["motors"]


def test_windowed_turning_term_is_not_gamed_by_a_flipping_wheel():
    """The issue's pre-test, on real rollouts: one wheel at +1 and the other flipping between
    +1 and -1 every control step earns full marks half the time when the turning term reads
    one step; averaged over 10 steps it earns what driving one wheel alone does."""
    scores = {}
    for window in (1, 10):
        spec = load_spec("obstacle", ["steps=200", "fitness.variant=fm",
                                      f"fitness.window={window}"])
        flip, m = _per_step(spec, _biased(spec, 5.0, 0.5, right_loop=-6.0))
        assert (m[:, 0] > 0.99).all() and (np.abs(m[5:, 1]) > 0.99).all()
        assert (np.sign(m[5:-1, 1]) != np.sign(m[6:, 1])).all()  # flips every step
        one, m1 = _per_step(spec, _biased(spec, 5.0, 0.0))
        assert (m1[:, 0] > 0.99).all() and (m1[:, 1] == 0).all()
        scores[window] = (flip, one)
    flip1, one1 = scores[1]
    assert flip1 > 2.5 * one1  # per step: gamed
    flip10, one10 = scores[10]
    assert flip10 < 1.1 * one10  # windowed: no better than the one-wheel pivot


def test_constant_input_is_one_neuron_at_1_in_every_path():
    """inputs=[proximity, constant]: a ninth input that reads 1.0, so a synapse from it is a
    drive (biases stay zero); the evaluator equals the composer task with it."""
    over = ["steps=200", "inputs=[proximity,constant]"]
    spec = load_spec("obstacle", over)
    assert spec.input_labels[-1] == "c0" and len(spec.input_labels) == 9
    g = Genome.initial(spec.input_labels, OUTPUTS)
    c, left, right = 8, 9, 10
    g.synapses.update({(c, left): 0.8, (c, right): 0.8, (0, right): -2.0, (7, left): -2.0})
    res = Rollout(spec).run(g, 4, trace=True)
    assert (res.trace["motors"][0] > 0.4).all()  # the drive, against the IR floors' -2 x 0.06
    g0 = g.copy()
    del g0.synapses[(c, left)], g0.synapses[(c, right)]
    assert (Rollout(spec).run(g0, 4, trace=True).trace["motors"][0] < 0).all()
    ref = composer_episode("obstacle", over, g, 4)
    assert np.array_equal(res.trace["reward"], ref["reward"])
    pop = [g, *population(spec, 2)]
    assert LocalEvaluator(spec).evaluate(pop, 4)[0].fitness == ref["fitness"]
