"""Network dynamics against hand computation, determinism, and single-neuron hysteresis."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import Network, bistable_interval, hysteresis, self_loop
from ens3_mj.ens3.variation import VariationParams, mutate
from ens3_mj.errors import UserError


def three_neuron() -> Genome:
    """Input 0, output 1, hidden 2 with recurrence: 0->1, 0->2, 2->1, 1->1, 2->2, 1->2."""
    g = Genome.initial(["x"], ["y"])
    g.hidden = [2]
    g.next_id = 3
    g.bias = {1: 0.1, 2: -0.2}
    g.synapses = {(0, 1): 0.7, (0, 2): 1.3, (2, 1): -0.9, (1, 1): 0.5, (2, 2): 1.5, (1, 2): 0.4}
    return g


def test_matches_hand_computation():
    net = Network(three_neuron())
    assert net.ids == [0, 1, 2]
    xs = [0.5, -1.0, 0.25, 0.0]
    y = h = 0.0
    for x in xs:
        # synchronous: both units read the previous outputs, the input is the current one
        y, h = (
            math.tanh(0.1 + 0.7 * x - 0.9 * h + 0.5 * y),
            math.tanh(-0.2 + 1.3 * x + 1.5 * h + 0.4 * y),
        )
        out = net.step(np.array([x]))
        assert out[0] == pytest.approx(y, abs=1e-14)
        assert net.state[2] == pytest.approx(h, abs=1e-14)
        assert net.state[0] == x  # the input unit is a linear buffer


def test_matrix_layout_and_delays():
    g = Genome.initial(["a", "b"], ["out"])
    g.hidden = [7]
    g.next_id = 8
    g.bias[7] = 0.0
    g.synapses = {(0, 2): 1.0, (1, 7): 2.0, (7, 2): 1.0}
    net = Network(g)
    assert net.ids == [0, 1, 2, 7]
    assert net.W.shape == (2, 4)
    assert net.W[0, 0] == 1.0 and net.W[1, 1] == 2.0 and net.W[0, 3] == 1.0
    assert net.theta.tolist() == [0.0, 0.0]
    # an input reaches the output in one step, through the hidden unit in two
    y1 = net.step(np.array([0.0, 1.0]))[0]
    assert y1 == 0.0 and net.state[3] == pytest.approx(math.tanh(2.0))
    y2 = net.step(np.array([0.0, 0.0]))[0]
    assert y2 == pytest.approx(math.tanh(math.tanh(2.0)))


def test_reset_views_and_run():
    net = Network(three_neuron())
    out = net.step(np.array([1.0]))
    first = out.copy()
    assert np.shares_memory(out, net.state)  # a live view, documented: copy to keep
    net.step(np.array([-1.0]))
    assert not np.array_equal(out, first)
    net.reset()
    assert not net.state.any()
    ys = net.run(np.array([[0.5], [-1.0], [0.25]]))
    net.reset()
    again = np.array([net.step(np.array([v])).copy() for v in (0.5, -1.0, 0.25)])
    assert np.array_equal(ys, again)
    with pytest.raises(ValueError):
        net.run(np.zeros((3, 2)))


def test_bit_identical_for_equal_genomes():
    rng = np.random.default_rng(5)
    params = VariationParams(p_insert_neuron=0.2, p_insert_synapse=0.5, evolve_bias=True)
    g = Genome.initial([f"s{k}" for k in range(16)], ["l", "r"])
    for _ in range(60):
        g = mutate(g, params, rng)
    clone = Genome.from_dict(json.loads(g.dumps()))  # different dict order, same network
    xs = np.random.default_rng(1).random((500, 16))
    a, b = Network(g).run(xs), Network(clone).run(xs)
    assert a.tobytes() == b.tobytes()


def test_empty_network_outputs_zero():
    net = Network(Genome.initial(["a"], ["b", "c"]))
    assert net.step(np.array([3.0])).tolist() == [0.0, 0.0]


def test_self_excitation_above_one_gives_hysteresis():
    up, down, interval = hysteresis(2.0, settle=300)
    assert interval is not None
    lo, hi = interval
    exact_lo, exact_hi = bistable_interval(2.0)
    step = 2 * (2.0 + 1.0) / 800
    assert abs(lo - exact_lo) < 2 * step and abs(hi - exact_hi) < 2 * step
    # inside the interval the two sweeps sit on two different stable states
    mid = len(up) // 2
    assert up[mid] < -0.9 and down[mid] > 0.9
    for o in (up[mid], down[mid]):
        assert math.tanh(2.0 * o) == pytest.approx(o, abs=1e-9)  # a fixed point
        assert 2.0 * (1 - o**2) < 1.0  # and a stable one


def test_self_weight_below_one_has_no_hysteresis():
    for w in (0.5, 0.9, -0.5):
        up, down, interval = hysteresis(w)
        assert interval is None
        assert np.allclose(up, down, atol=1e-2)
    assert bistable_interval(0.9) is None


def test_bias_shifts_the_interval_and_evolved_neuron_helper():
    g = Genome.initial(["x"], ["y"])
    g.synapses[(1, 1)] = 3.0
    g.bias[1] = 0.5
    w, b = self_loop(g, 1)
    assert (w, b) == (3.0, 0.5)
    lo, hi = hysteresis(w, b, inputs=np.linspace(-4, 4, 801))[2]
    exact = bistable_interval(w, b)
    assert lo == pytest.approx(exact[0], abs=0.05) and hi == pytest.approx(exact[1], abs=0.05)
    assert (lo + hi) / 2 == pytest.approx(-0.5, abs=0.05)
    with pytest.raises(UserError):
        self_loop(g, 0)
