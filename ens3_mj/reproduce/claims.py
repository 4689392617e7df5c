"""The claims of the paper as a registry of (number, title, needs, measure): each measure
re-runs the runs' genomes and returns {rows, passed, metric, ...} for the report."""

from __future__ import annotations

import dataclasses
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import (
    REFERENCE_NAMES,
    ablate,
    bistable_elements,
    circling_optimum,
    coverage_at,
    drive_through,
    element_history,
    exploration,
    ideal_sweep,
    lamp_approach,
    light_profile,
    nearest_reference,
    reference,
    sweep_step,
    transfer_starts,
    turning_radius,
    without_lamps,
)
from ..config import TaskSpec, load_spec
from ..ens3.genome import Genome
from ..evaluation import Rollout
from ..rundir import RunDir
from .runs import Settings, final_genome, gen_genome, light_best, run_steps, validated


def spec_steps(task: str, steps: int) -> TaskSpec:
    return load_spec(task, [f"steps={steps}"])


def evaluate_starts(genome: Genome, spec: TaskSpec, starts: int, seed0: int = 1000):
    return Rollout(spec).run_starts(genome, [seed0 + k for k in range(starts)], trace=True)


def median(xs: list[float]) -> float:
    xs = [x for x in xs if x == x]
    return float(statistics.median(xs)) if xs else float("nan")



# -- the claims ------------------------------------------------------------------------------

HORIZONS = (5000, 20000)  # claim 1: coverage after this many steps
QUICK_HORIZONS = (600, 2000)
#: Steps at which the coverage curves of Fig. 6 are read.
CURVE_POINTS = 40


def _explore_row(name: str, ex: list, f1: dict[str, float] | None = None) -> dict[str, Any]:
    row = {"run": name, "best_F1": None, "F1_max": None, **(f1 or {})}
    row.update({"starts": len(ex), "collisions": sum(e.collided for e in ex),
                "F1_fresh": median([e.f1 for e in ex]),
                "coverage_short": median([e.coverage[0] for e in ex]),
                "coverage_long": median([e.coverage[1] for e in ex]),
                "wall_distance_m": median([e.clearance for e in ex]),
                "backwards": median([e.backwards for e in ex])})
    return row


def _curve(ex: list, arena: dict, steps: np.ndarray) -> list[float]:
    return [median(list(c)) for c in zip(*[coverage_at(e.path, arena, steps.tolist())
                                           for e in ex], strict=True)]


def claim_1(runs: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """Obstacle avoidance by generation 35: fast, no collision, nearly all of the space."""
    spec = spec_steps("obstacle", s.steps("obstacle"))
    horizons = QUICK_HORIZONS if s.quick else HORIZONS
    n = s.starts(10)
    grid = np.linspace(0, horizons[1], CURVE_POINTS).astype(int)
    refs, rows, curves = {}, [], {}
    for name in REFERENCE_NAMES:
        ex = exploration(reference(name), spec, n, horizons)
        rows.append(_explore_row(f"reference: {name}", ex))
        refs[name] = (rows[-1]["coverage_long"], rows[-1]["wall_distance_m"])
        curves[name] = _curve(ex, spec.arena, grid)
    for run in runs["obstacle"]:
        h = RunDir(run).columns()
        picks = [("gen35", gen_genome(run, 35)), ("last", gen_genome(run, 10**9))]
        won = validated(run)
        if won is not None:  # the run validated its winner: measured beside the two bests
            picks.append(("winner", won))
        for label, (g, genome) in picks:
            ex = exploration(genome, spec, n, horizons)
            row = _explore_row(f"{run.name} gen {g}", ex,
                               {"best_F1": float(h["best_task_fitness"][g]),
                                "F1_max": 2 * run_steps(run)})
            row["resembles"] = nearest_reference(row["coverage_long"], row["wall_distance_m"],
                                                 refs)
            row["which"] = label  # which best: generation 35 or the last
            rows.append(row)
            if label == "last":
                curves[run.name] = _curve(ex, spec.arena, grid)
    steps, cov = ideal_sweep(spec.arena, sweep_step(spec))
    curves["ideal sweep"] = [float(np.interp(t, steps, cov)) for t in grid]
    ceiling = [float(np.interp(t, steps, cov)) for t in horizons]
    ok_starts = 0.9 * n
    passed = all(median([r["coverage_long"] for r in rows if r.get("which") == w]) >= 0.80
                 and median([n - r["collisions"] for r in rows if r.get("which") == w])
                 >= ok_starts for w in ("gen35", "last"))
    bests = [r["resembles"] for r in rows if r.get("which") == "last"]
    return {"rows": rows, "passed": passed, "curve_steps": grid.tolist(), "curves": curves,
            "metric": f"best F1 (history.csv) at generation 35 and the last; the bests of both "
                      f"and the two hand-built reference controllers (ens3_mj/references) re-run "
                      f"from {n} fresh starts: F1 of the task's {spec.steps}-step episode "
                      f"(F1_fresh, median), and one episode of {horizons[1]} steps that runs on "
                      f"after a contact: collisions (starts with one), median coverage of the "
                      f"free 5 cm cells at {horizons[0]} and {horizons[1]} steps, mean distance "
                      "to the nearest wall or obstacle, share of steps driving backwards. Holds "
                      f"when, for generation 35 and the last alike, the median over seeds covers "
                      f">= 80 % at {horizons[1]} steps with no collision in >= 9 of 10 starts. "
                      "`resembles`: the nearest reference in (coverage at the long horizon, wall "
                      "distance / 10 cm); the last bests resemble "
                      + ", ".join(f"{k} ({bests.count(k)} of {len(bests)})"
                                  for k in REFERENCE_NAMES if k in bests)
                      + f". Ceiling (a near-ideal sweep with the true map, "
                      f"analysis.ideal_sweep): {ceiling[0]:.2f} at {horizons[0]} steps, "
                      f"{ceiling[1]:.2f} at {horizons[1]}; 70 % after "
                      f"{steps[np.searchsorted(cov, 0.7)]:.0f} steps (Fig. 6)"}


def claim_2(runs_: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """Raised deletion probabilities shrink the networks while performance stays."""
    runs = runs_["obstacle"]
    spec = spec_steps("obstacle", s.steps("obstacle"))
    # the deletion probabilities rise at generation 50: compare its last generation before
    # (49: every earlier network was bred with the low ones) with generation 150
    a, b = (5, 10) if s.quick else (49, 150)
    rows = []
    for run in runs:
        ga, genome_a = gen_genome(run, a)
        gb, genome_b = gen_genome(run, b)
        fa = np.mean([r.fitness for r in evaluate_starts(genome_a, spec, s.starts(5))])
        fb = np.mean([r.fitness for r in evaluate_starts(genome_b, spec, s.starts(5))])
        size_a = genome_a.n_hidden + genome_a.n_synapses
        size_b = genome_b.n_hidden + genome_b.n_synapses
        rows.append({"run": run.name, f"size_gen{ga}": size_a, f"size_gen{gb}": size_b,
                     "size_ratio": size_b / max(size_a, 1), f"F1_gen{ga}": float(fa),
                     f"F1_gen{gb}": float(fb), "fitness_ratio": float(fb / fa) if fa else 0.0})
    passed = (median([r["size_ratio"] for r in rows]) <= 0.70
              and median([r["fitness_ratio"] for r in rows]) >= 0.95)
    return {"rows": rows, "passed": passed,
            "metric": f"best of gen {b} vs gen {a}: hidden+synapses ratio (<= 0.70) and mean F1 "
                      f"re-evaluated on the same {s.starts(5)} starts (ratio >= 0.95)"}


def claim_3(runs_: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """Generalisation to the unseen obstacle layout."""
    runs = runs_["obstacle"]
    spec = spec_steps("obstacle_test", s.steps("obstacle"))
    rows = []
    for run in runs:
        _, genome = final_genome(run)
        res = evaluate_starts(genome, spec, s.starts(5))
        rows.append({"run": run.name, "mean_F1": float(np.mean([r.fitness for r in res])),
                     "collisions": sum(r.collided for r in res), "starts": len(res)})
    return {"rows": rows, "passed": None,
            "metric": "last best in obstacle_test: mean F1 and collisions (no threshold)"}



def claim_4(runs_: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """Light seeking: reach and stay (one lamp), closest front lamp (two), follow (moving)."""
    runs = runs_["light"]
    steps = s.steps("light")
    rows = []
    for run in runs:
        g, genome = light_best(run, s)
        one = lamp_approach(genome, spec_steps("light", steps), s.starts(20), seed=2000)
        two = lamp_approach(genome, spec_steps("light_two", steps), s.starts(20), seed=3000)
        mov = lamp_approach(genome, spec_steps("light_moving", steps), s.starts(5), seed=4000)
        front = [a for a in two if a.front_lamp >= 0]  # starts with a lamp in front
        rows.append({
            "run": run.name, "generation": g,
            "reach_fraction": sum(a.reached for a in one) / len(one),
            "mean_dist_2nd_half_m": float(np.mean([a.mean_distance_second_half for a in one])),
            "two_lamps_front_fraction": (sum(a.first_lamp == a.front_lamp for a in front)
                                         / max(len(front), 1)),
            "two_lamps_reached": f"{sum(a.reached for a in two)}/{len(two)}",
            "two_lamps_starts_with_one_in_front": len(front),
            "moving_mean_dist_2nd_half_m": float(np.mean([a.mean_distance_second_half
                                                          for a in mov])),
            "backwards_share": median([a.backwards for a in one]),
        })
    ring = np.round(np.arange(0.03, 0.301, 0.005), 3)
    brightest = float(ring[int(np.argmax(light_profile(spec_steps("light", steps), ring)))])
    optimum, _ = circling_optimum(spec_steps("light", steps), ring)
    for r in rows:
        r["F2_optimal_circle_m"] = optimum
    passed = (median([r["reach_fraction"] for r in rows]) >= 0.9
              and median([r["mean_dist_2nd_half_m"] for r in rows]) < 0.15
              and median([r["two_lamps_front_fraction"] for r in rows]) >= 0.9
              and median([r["moving_mean_dist_2nd_half_m"] for r in rows]) < 0.20)
    return {"rows": rows, "passed": passed,
            "metric": f"best of the last generation from {s.starts(20)} starts: within 10 cm "
                      "(>= 90 %), mean over starts of the mean distance over the second half "
                      "(< 15 cm); two lamps: of the starts with a lamp within 90 degrees of the "
                      "heading, the share that reaches the closest such lamp first (a start "
                      "that reaches none counts against; >= 90 %); moving lamp: mean distance "
                      "over the second half (< 20 cm); medians over seeds; every part must "
                      "hold. backwards_share: median share of steps driving backwards (one lamp). "
                      "For reference: a robot facing the lamp reads the most light (F2's light "
                      f"term is largest) with its centre {brightest * 100:.1f} cm from it, and F2 "
                      "pays the most per step to a robot circling the lamp at full speed with a "
                      f"radius of {optimum * 100:.1f} cm (analysis.circling_optimum; "
                      "F2_optimal_circle_m beside the measured mean_dist_2nd_half_m)"}


def claim_5(runs_: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """No light: wide curve; ablated proximity synapses: turn on the spot, still seek light."""
    runs = runs_["light"]
    steps = min(s.steps("light"), 2000)
    dark = without_lamps(spec_steps("light", steps))
    rows = []
    for run in runs:
        _, genome = light_best(run, s)
        cut = ablate(genome, "proximity")
        r_dark = median([turning_radius(r.trace["pose"])
                         for r in evaluate_starts(genome, dark, 3, 5000)])
        r_cut = median([turning_radius(r.trace["pose"])
                        for r in evaluate_starts(cut, dark, 3, 5000)])
        lit = lamp_approach(cut, spec_steps("light", s.steps("light")), s.starts(10), seed=6000)
        rows.append({"run": run.name, "radius_dark_m": r_dark, "radius_ablated_dark_m": r_cut,
                     "ablated_reach_fraction": sum(a.reached for a in lit) / len(lit),
                     "proximity_synapses_cut": genome.n_synapses - cut.n_synapses})
    passed = (median([r["radius_dark_m"] for r in rows]) >= 0.10
              and median([r["radius_ablated_dark_m"] for r in rows]) < 0.03
              and median([r["ablated_reach_fraction"] for r in rows]) >= 0.9)
    return {"rows": rows, "passed": passed,
            "metric": "median turning radius in the dark (3 starts), intact (a wide curve: "
                      ">= 10 cm) and without the synapses from the proximity inputs (on the "
                      "spot: < 3 cm); the ablated robot's reach fraction with the lamp (>= 90 "
                      "%); medians over seeds"}


def claim_6(runs: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """Small networks; bistable elements (hysteresis), in every generation and the population."""
    rows = []
    for task in ("obstacle", "light"):
        for run in runs[task]:
            g, genome = (gen_genome(run, 10 if s.quick else 150) if task == "obstacle"
                         else light_best(run, s))
            els = bistable_elements(genome)
            hist = element_history(run)
            spec = spec_steps(task, s.steps(task))
            trace = Rollout(spec).run(genome, 1000, trace=True).trace
            drives = drive_through(genome, spec, trace, els)
            rows.append({"run": run.name, "generation": g, "hidden": genome.n_hidden,
                         "synapses": genome.n_synapses,
                         "self_loops": sum(e.length == 1 for e in els),
                         "loops_2": sum(e.length == 2 for e in els),
                         "loops_3": sum(e.length == 3 for e in els),
                         "driven_through": sum(d.driven for d in drives),
                         "gens_with_bistable": f"{hist['generations_with']}/"
                                               f"{len(hist['generations'])}",
                         "longest_persistence_gens": hist["longest_persistence"],
                         "population_share": hist["population_share"]})
    with_b = {t: sum(r["self_loops"] + r["loops_2"] + r["loops_3"] > 0
                     for r in rows if r["run"].startswith(t)) for t in ("obstacle", "light")}
    return {"rows": rows, "passed": None,
            "metric": "sizes of the reported bests; their bistable elements "
                      "(analysis.bistable_elements: positive feedback loops of 1-3 non-input "
                      "neurons, outputs included, with loop gain > 1: self-loops w > 1, "
                      "two- and three-neuron loops), and how many of them one rollout from a "
                      "fresh start drives through their hysteresis interval (net input below the "
                      "lower and above the upper switching threshold); over the whole run: "
                      "generations whose best holds one, the longest time one element (the same "
                      "neurons) stays in the best without a break, and the share of the last "
                      "population holding one (checkpoint.json). Reported bests with a bistable "
                      f"element: obstacle {with_b['obstacle']} of {len(runs['obstacle'])}, light "
                      f"{with_b['light']} of {len(runs['light'])}"}


def claim_7(runs: dict[str, list[Path]], s: Settings) -> dict[str, Any]:
    """Transfer to the (virtual) robot, from many starts."""
    rows = []
    duration = 3.0 if s.quick else 30.0
    n = s.starts(10)
    twin = "default"
    for task in ("light", "obstacle"):
        for run in runs[task]:
            g, _ = light_best(run, s) if task == "light" else final_genome(run)
            t = transfer_starts(RunDir(run).genome_file(g), task, range(7, 7 + n), duration)
            twin = t.twin
            lo, hi = t.spread
            rep = t.reports
            rows.append({"run": run.name, "starts": n, "ratio_median": t.median,
                         "ratio_p10": lo, "ratio_p90": hi,
                         "sim_fitness_median": median([r.sim.fitness for r in rep]),
                         "robot_fitness_median": median([r.robot.fitness for r in rep]),
                         "sim_saturated_starts": sum(r.sim.saturated_front_steps > 0
                                                     for r in rep),
                         "robot_saturated_starts": sum(r.robot.saturated_front_steps > 0
                                                       for r in rep),
                         "path_divergence_median_m": median(
                             [r.path_divergence_mean_m for r in rep]),
                         "overruns": sum(r.robot.overruns for r in rep)})
    passed = all(median([r["ratio_median"] for r in rows if r["run"].startswith(t)]) >= 0.9
                 for t in ("light", "obstacle"))
    return {"rows": rows, "passed": passed,
            "metric": f"fitness on the virtual Khepera ({twin} robot model) over the serial "
                      f"protocol at 38400 baud / simulated fitness, {duration:.0f} s from each of "
                      f"{n} matching starts per genome (median and 10th-90th percentile of the "
                      "ratio), both scored from the readings as a robot must be (F1 ends at the "
                      "first saturated front reading); the median over seeds of the per-genome "
                      "medians must be >= 0.9 for the light seekers and the obstacle avoiders "
                      "each"}


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim of the paper: what it says, which experiments' runs it needs, how to measure
    it (runs by experiment, settings) -> {rows, passed, metric, ...}."""

    number: int
    title: str
    needs: tuple[str, ...]
    measure: Callable[[dict[str, list[Path]], Settings], dict[str, Any]]


CLAIMS: dict[int, Claim] = {c.number: c for c in (
    Claim(1, "Obstacle avoidance by generation 35 (section 3.1)", ("obstacle",), claim_1),
    Claim(2, "Raised deletion probabilities shrink the networks (section 3.1)", ("obstacle",),
          claim_2),
    Claim(3, "Generalisation to an unseen obstacle layout", ("obstacle",), claim_3),
    Claim(4, "Light seeking (section 4.2, Fig. 5)", ("light",), claim_4),
    Claim(5, "No light: wide curve; ablated proximity synapses: turning on the spot",
          ("light",), claim_5),
    Claim(6, "Evolved networks are small; hysteresis", ("obstacle", "light"), claim_6),
    Claim(7, "Transfer to the (virtual) robot", ("obstacle", "light"), claim_7),
)}
