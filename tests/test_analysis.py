"""Analysis tools on real rollouts and hand-made genomes."""

from __future__ import annotations

import numpy as np

from ens3_mj.analysis import (
    ablate,
    coverage,
    free_cells,
    front_lamp,
    lamp_approach,
    light_profile,
    self_excitatory,
    turning_radius,
    without_lamps,
)
from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.evaluator import Rollout

LABELS = [f"ir{i}" for i in range(8)] + [f"ls{i}" for i in range(8)]
OUT = ["motor_left", "motor_right"]


def _genome(synapses: dict, bias: dict | None = None, hidden: list | None = None) -> Genome:
    g = Genome.initial(LABELS, OUT)
    g.synapses = dict(synapses)
    g.hidden = list(hidden or [])
    for h in g.hidden:
        g.bias[h] = 0.0
    g.next_id = 18 + len(g.hidden)
    g.bias.update(bias or {})
    g.validate()
    return g


def test_coverage_of_a_sweep_and_of_a_point():
    arena = load_spec("obstacle").arena
    cells = free_cells(arena)
    assert 250 < len(cells) < 400  # 1 m square minus walls' margin and obstacles
    assert coverage(cells, arena) == 1.0
    assert coverage(np.array([[0.4, 0.4]]), arena) == 1 / len(cells)


def test_turning_radius_straight_curve_spin():
    t = np.linspace(0, 2 * np.pi, 400)
    circle = np.stack([0.3 * np.cos(t), 0.3 * np.sin(t), t + np.pi / 2], axis=1)
    assert abs(turning_radius(circle) - 0.3) < 0.01
    spin = np.stack([np.zeros(400), np.zeros(400), t], axis=1)
    assert turning_radius(spin) < 1e-6
    line = np.stack([np.linspace(0, 1, 400), np.zeros(400), np.zeros(400)], axis=1)
    assert turning_radius(line) == 100.0
    # standing still says nothing about a curve: those windows are left out
    still = np.concatenate([np.zeros((400, 3)), circle])
    assert abs(turning_radius(still) - 0.3) < 0.01
    assert np.isnan(turning_radius(np.zeros((400, 3))))


def test_front_lamp_is_the_closest_within_90_degrees_of_the_heading():
    lamps = np.array([[0.3, -0.1], [-0.1, -0.05]])
    assert front_lamp((0.0, 0.0, 0.0), lamps) == 0  # the closer one is behind
    assert front_lamp((0.0, 0.0, np.pi), lamps) == 1
    assert front_lamp((0.0, 0.0, np.pi / 2), lamps) == -1  # both behind
    assert front_lamp((0.0, 0.0, -np.pi / 2), lamps) == 1  # both ahead: the closer


def test_ablation_removes_exactly_the_group_synapses():
    g = _genome({(0, 16): 1.0, (9, 17): 2.0, (16, 17): -1.0, (10, 18): 0.5, (18, 16): 1.0},
                hidden=[18])
    a = ablate(g, "proximity")
    assert set(a.synapses) == {(9, 17), (16, 17), (10, 18), (18, 16)}
    b = ablate(g, "light")
    assert set(b.synapses) == {(0, 16), (16, 17), (18, 16)}
    assert len(g.synapses) == 5  # the original is untouched


def test_braitenberg_light_seeker_reaches_the_lamp_and_ablation_changes_the_dark_path():
    # crossed excitation from light sensors (left sensors drive the right wheel), plus a
    # constant forward drive through biases
    syn = {(8 + 1, 17): 3.0, (8 + 2, 17): 3.0, (8 + 4, 16): 3.0, (8 + 3, 16): 3.0,
           (8 + 0, 17): 2.0, (8 + 5, 16): 2.0, (8 + 7, 17): 3.0, (8 + 6, 16): -3.0,
           (1, 16): 0.6, (4, 17): -0.6}
    g = _genome(syn, bias={16: 0.3, 17: 0.35})
    spec = load_spec("light", ["steps=1000"])
    res = lamp_approach(g, spec, starts=3, seed=5)
    # a hand-made seeker can get stuck in a corner; most starts reach the lamp
    assert sum(a.reached for a in res) >= 2, [a.min_distance for a in res]
    assert all(a.reached == (a.min_distance < 0.10) for a in res)
    assert all(a.first_lamp == 0 for a in res if a.reached)
    dark = Rollout(without_lamps(spec)).run(g, 5, trace=True)
    r_dark = turning_radius(dark.trace["pose"])
    assert r_dark > 0.1  # biases 0.3 / 0.35: a wide curve
    spin = _genome(syn, bias={16: -0.3, 17: 0.3})
    r_spin = turning_radius(Rollout(without_lamps(spec)).run(spin, 5, trace=True).trace["pose"])
    assert r_spin < 0.03


def test_self_excitatory_neurons_and_hysteresis():
    g = _genome({(18, 18): 2.5, (19, 19): 0.5, (0, 18): 1.0, (18, 16): 1.0, (19, 17): 1.0},
                hidden=[18, 19])
    found = {s.neuron: s for s in self_excitatory(g)}
    assert set(found) == {18, 19}
    assert found[18].bistable is not None and found[18].bistable[0] < 0 < found[18].bistable[1]
    assert found[19].bistable is None


def test_light_profile_is_brightest_at_the_bulb():
    spec = load_spec("light")
    r = np.arange(0.04, 0.30, 0.01)  # from the robot's rim touching the 40 mm high bulb outwards
    prof = light_profile(spec, r)
    assert r[int(np.argmax(prof))] == 0.04  # no ring: the closer, the brighter (issue 11)
    assert np.all(np.diff(prof) < 0), prof
    assert prof[0] > 0.95 and prof[-1] < 0.6
