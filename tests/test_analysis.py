"""Analysis tools on real rollouts and hand-made genomes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from ens3_mj.analysis import (
    REFERENCE_NAMES,
    REFERENCES,
    ablate,
    backwards_share,
    bistable_elements,
    circling_optimum,
    coverage,
    coverage_at,
    drive_through,
    element_history,
    exploration,
    free_cells,
    front_lamp,
    ideal_sweep,
    lamp_approach,
    light_profile,
    loop_interval,
    mean_clearance,
    nearest_reference,
    network_states,
    reference,
    self_excitatory,
    sweep_step,
    transfer_starts,
    turning_radius,
    without_lamps,
)
from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import bistable_interval
from ens3_mj.evaluation import Rollout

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


# -- the measures of issue 12 ------------------------------------------------------------------

def _obstacle_genome(synapses: dict, hidden: list | None = None) -> Genome:
    g = Genome.initial(LABELS[:8], OUT)
    g.hidden = list(hidden or [])
    for h in g.hidden:
        g.bias[h] = 0.0
    g.next_id = 10 + len(g.hidden)
    g.synapses = dict(synapses)
    g.validate()
    return g


def test_bistable_elements_of_every_length_and_sign():
    # ids: inputs 0..15, outputs 16, 17, hidden 18..22
    syn = {(18, 18): 2.5, (19, 19): 0.5,  # a switch; a self-loop too weak for two states
           (18, 20): 2.0, (20, 18): 0.8,  # two-neuron loop, gain 1.6
           (16, 21): -2.0, (21, 16): -1.0,  # through an output, two inhibitions: gain 2
           (17, 22): 2.0, (22, 17): -1.0,  # gain -2: an oscillator, not a switch
           (19, 20): 1.5, (20, 22): 1.5, (22, 19): 1.5,  # three-neuron loop, gain 3.375
           (0, 18): 1.0, (1, 16): 1.0}
    g = _genome(syn, hidden=[18, 19, 20, 21, 22])
    found = {e.neurons: e for e in bistable_elements(g)}
    assert set(found) == {(18,), (18, 20), (16, 21), (19, 20, 22)}
    assert found[(18, 20)].gain == 1.6 and found[(18,)].kind == "self-loop"
    assert found[(16, 21)].kind == "2-neuron loop"
    assert {e.neurons for e in bistable_elements(g, max_length=2)} == {(18,), (18, 20), (16, 21)}
    assert bistable_elements(_genome({(0, 16): 3.0})) == []


def test_loop_interval_of_a_self_loop_is_the_analytic_one_and_a_loop_has_one_too():
    g = _genome({(18, 18): 2.0}, bias={18: 0.3}, hidden=[18])
    (el,) = bistable_elements(g)
    lo, hi = loop_interval(g, el)
    a_lo, a_hi = bistable_interval(2.0, 0.3)
    step = 2 * (2.0 + 0.3 + 1.0) / 800  # the sweep's grid spacing
    assert abs(lo - a_lo) <= 2 * step and abs(hi - a_hi) <= 2 * step
    loop = _genome({(18, 19): 2.0, (19, 18): 2.0}, hidden=[18, 19])
    (el2,) = bistable_elements(loop)
    lo2, hi2 = loop_interval(loop, el2)
    assert lo2 < 0 < hi2
    weak = _genome({(18, 19): 0.9, (19, 18): 0.9}, hidden=[18, 19])
    assert bistable_elements(weak) == []


def _trace(front: list[float], back: list[float]) -> dict[str, np.ndarray]:
    n = len(front)
    prox = np.zeros((n + 1, 8))
    prox[:n, 2] = front
    prox[:n, 6] = back
    return {"proximity": prox, "light": np.full((n + 1, 8), 500.0), "motors": np.zeros((n, 2))}


def test_drive_through_needs_both_thresholds_crossed():
    # h10 = tanh(2 h10 + 4 ir2 - 4 ir6): the front sensor switches it on, the rear one off
    g = _obstacle_genome({(10, 10): 2.0, (2, 10): 4.0, (6, 10): -4.0, (10, 8): 1.0}, [10])
    spec = load_spec("obstacle")
    on = [0.0] * 5 + [800.0] * 10 + [0.0] * 20
    off = [0.0] * 20 + [800.0] * 10 + [0.0] * 5
    (d,) = drive_through(g, spec, _trace(on, off))
    assert d.driven and d.switches == 1  # on, then off (the zero start is neither state)
    assert d.input_min < d.interval[0] < d.interval[1] < d.input_max
    (d1,) = drive_through(g, spec, _trace(on, [0.0] * 35))
    assert not d1.driven and d1.input_min == 0.0  # switched on, never back
    # the replayed network is the one that ran: its outputs are the rollout's motors
    r = Rollout(load_spec("obstacle", ["steps=300"])).run(reference("wall_follower"), 3, True)
    _, _, outs = network_states(reference("wall_follower"), spec, r.trace)
    assert np.array_equal(outs[1:, 8:10], r.trace["motors"])


def test_element_history_counts_every_generation_and_the_population(tmp_path):
    (tmp_path / "genomes").mkdir()
    plain = _obstacle_genome({(0, 8): 1.0, (10, 9): 1.0}, [10])
    loop = _obstacle_genome({(0, 8): 1.0, (10, 10): 2.0, (10, 9): 1.0}, [10])
    for gen, g in enumerate([plain, loop, loop, loop, plain, loop]):
        g.save(tmp_path / "genomes" / f"gen_{gen:04d}.json")
    pop = [{"protected": k == 0, "genome": (loop if k == 0 else plain).to_dict()}
           for k in range(4)]
    (tmp_path / "checkpoint.json").write_text(json.dumps({"state": {"population": pop}}))
    h = element_history(tmp_path)
    assert h["per_generation"] == [0, 1, 1, 1, 0, 1]
    assert h["generations_with"] == 4
    assert h["persistence"] == [3, 1] and h["longest_persistence"] == 3
    assert h["population_share"] == 0.25


def test_coverage_at_two_horizons_and_the_ideal_sweep_ceiling():
    arena = load_spec("obstacle").arena
    cells = free_cells(arena)
    path = np.concatenate([cells[:10], cells[:10], cells[10:30]])  # 40 poses, 30 cells
    assert coverage_at(path, arena, [9, 19, 39]) == [10 / len(cells), 10 / len(cells),
                                                     30 / len(cells)]
    steps, cov = ideal_sweep(arena, sweep_step(load_spec("obstacle")))
    assert np.all(np.diff(steps) > 0) and np.all(np.diff(cov) > 0)
    assert cov[-1] > 0.95  # the few cells it cannot reach are walled in by obstacles
    at70 = steps[np.searchsorted(cov, 0.70)]
    assert 2500 < at70 < 4500  # the "70 % only after about 3200 steps"
    assert abs(mean_clearance(np.array([[0.0, 0.45]]), {"size": 1.0}) - 0.05) < 1e-12


def test_reference_controllers_explore_and_follow_walls():
    spec = load_spec("obstacle", ["steps=2000"])
    res = {name: exploration(reference(name), spec, starts=10, horizons=(2000, 6000))
           for name in REFERENCE_NAMES}
    for name, runs in res.items():
        assert all(reference(name).bias[n] == 0.0 for n in reference(name).noninput_ids)
        assert sum(r.collided for r in runs) <= 1, name  # both avoid walls
        assert all(r.coverage[0] <= r.coverage[1] for r in runs)
        assert all(r.f1 > 0 and r.backwards < 0.05 for r in runs), [r.backwards for r in runs]
    cov = {n: float(np.median([r.coverage[1] for r in v])) for n, v in res.items()}
    assert cov["braitenberg_explorer"] > 0.45 and cov["braitenberg_explorer"] > cov[
        "wall_follower"], cov
    # the wall follower: a wall within about 35 mm on its left most of the time, on the right
    # rarely. "Near" is the reading above the sensor's own drawn floor: in the measured IR model
    # a floor alone can exceed 100 counts (floors 28..160 in these seeds) and the range is about
    # 60 mm (the old test's "within 10 cm", > 100 counts, is beyond it). The nominal response
    # R(d) is 25 counts at 35 mm, 5 noise sd (docs/sensors.md): > 25 = a wall within ~35 mm
    long = dataclasses.replace(spec, steps=6000, terminate_on_collision=False)
    for r in Rollout(long).run_starts(reference("wall_follower"), [1000, 1001, 1002], True):
        sig = r.trace["proximity"] - r.trace["ir_floor"][0]
        assert np.mean(sig[:, :2].max(axis=1) > 25) > 0.6
        assert np.mean(sig[:, 4:6].max(axis=1) > 25) < 0.3
    refs = {n: (float(np.median([r.coverage[1] for r in v])),
                float(np.median([r.clearance for r in v]))) for n, v in res.items()}
    for name, (c, cl) in refs.items():
        assert nearest_reference(c, cl, refs) == name
    # its drive neuron is a switch that no run drives back (inputs are never negative)
    (d,) = drive_through(reference("braitenberg_explorer"), spec,
                         Rollout(spec).run(reference("braitenberg_explorer"), 3, True).trace)
    assert d.element.neurons == (10,) and not d.driven and d.switches == 0


def test_circling_optimum_and_driving_direction():
    spec = load_spec("light")
    radii = np.arange(0.04, 0.30, 0.01)
    r, f2 = circling_optimum(spec, radii)
    assert 0.05 <= r <= 0.25 and f2.max() > f2[0] and f2.max() > f2[-1]
    assert backwards_share(np.array([[1.0, 1.0], [-1.0, -0.5], [-0.2, 0.5], [0.0, 0.0]])) == 0.25


def test_transfer_from_many_starts_gives_a_spread():
    t = transfer_starts(REFERENCES / "braitenberg_explorer.json", "obstacle", range(10),
                        duration=1.0)
    assert len(t.ratios) == 10 and len({r.seed for r in t.reports}) == 10
    assert all(np.isfinite(t.ratios))
    lo, hi = t.spread
    assert lo <= t.median <= hi
    assert 0.5 < t.median < 1.5  # the explorer transfers: ratio near 1
    assert t.twin in ("default", "measured")
