"""fitness.forward_only: F2's M counts forward motion only, the same in the composer task, the
evaluator and the transfer check (one function, step_reward), on real rollouts."""

from __future__ import annotations

import numpy as np

import ens3_mj
from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import Network
from ens3_mj.evaluation import Rollout, network_inputs
from ens3_mj.transfer.__main__ import step_fitness

BASE = ["steps=300"]
FORWARD = [*BASE, "fitness.forward_only=true"]


def driver(spec, bias: float) -> Genome:
    """No synapses: both motors at tanh-of-bias, forwards (bias > 0) or backwards (< 0)."""
    g = Genome.initial(spec.input_labels, ["motor_left", "motor_right"])
    n = len(spec.input_labels)
    g.bias = {n: bias, n + 1: bias * 0.9}
    return g


def composer_rewards(overrides: list[str], genome: Genome, seed: int) -> np.ndarray:
    env = ens3_mj.load("light", seed=seed, overrides=overrides)
    spec = env.task.spec
    ts = env.reset()
    net = Network(genome)
    net.reset()
    out = []
    while not ts.last():
        ts = env.step(net.step(network_inputs(spec, ts.observation["proximity"],
                                              ts.observation["light"])))
        out.append(ts.reward)
    return np.array(out)


def test_forward_only_stops_paying_a_robot_that_drives_backwards():
    plain, forward = load_spec("light", BASE), load_spec("light", FORWARD)
    assert plain.fitness["forward_only"] == 0.0 and forward.fitness["forward_only"] == 1.0
    seed = 4
    back = driver(plain, -2.0)
    a = Rollout(plain).run(back, seed, trace=True)
    b = Rollout(forward).run(back, seed, trace=True)
    motors = a.trace["motors"]
    assert (motors < -0.5).all()  # really backwards, both wheels
    assert np.array_equal(a.trace["pose"], b.trace["pose"])  # scoring does not steer
    # the whole difference is alpha * M = alpha * (|M0| + |M1|): the forward variant pays none
    alpha = plain.fitness["alpha"]
    paid = alpha * np.abs(motors).sum(axis=1)
    np.testing.assert_allclose(a.trace["reward"] - b.trace["reward"], paid, rtol=1e-12)
    assert a.fitness - b.fitness > 0.1 * alpha * a.steps
    # forwards: both variants score the same
    ahead = driver(plain, 2.0)
    c = Rollout(plain).run(ahead, seed, trace=True)
    d = Rollout(forward).run(ahead, seed, trace=True)
    assert (c.trace["motors"] > 0.5).all()
    assert c.fitness == d.fitness


def test_forward_only_is_scored_alike_by_task_evaluator_and_transfer_check():
    forward = load_spec("light", FORWARD)
    for bias, seed in ((-2.0, 1), (1.5, 2)):
        genome = driver(forward, bias)
        res = Rollout(forward).run(genome, seed, trace=True)
        ref = composer_rewards(FORWARD, genome, seed)
        assert np.array_equal(res.trace["reward"], ref)
        terms = step_fitness(forward, res.trace["motors"], res.trace["light"][1:])
        assert np.array_equal(terms, res.trace["reward"])
