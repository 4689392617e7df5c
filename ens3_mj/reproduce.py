"""`python -m ens3_mj.reproduce [seeds=3] [claims=1,2] [runs=DIR] [quick=false] [evolve_steps=N]`

Runs the paper's experiments (or reuses finished run directories under `runs=`), measures each
claim of the paper with a number over every seed, and writes REPRODUCTION.md and the figures
(docs/repro/*.png). `quick=true` runs a small version of everything (pipeline check only: its
numbers say nothing about the paper) into runs=runs/repro-quick and REPRODUCTION-quick.md.
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .analysis import (
    ablate,
    coverage,
    lamp_approach,
    light_profile,
    self_excitatory,
    turning_radius,
    without_lamps,
)
from .cli import print_help, wants_help
from .config import TaskSpec, load_spec
from .ens3.genome import Genome, atomic_write_text
from .errors import UserError, run_cli
from .evaluator import Rollout
from .evolve import RunDir
from .figures import fig_network, fig_paths, fig_performance, read_history

FULL = {"obstacle": {"generations": 200}, "light": {"generations": 50}}
QUICK = {"obstacle": {"generations": 12, "population": 16, "steps": 600},
         "light": {"generations": 8, "population": 16, "steps": 600}}


@dataclasses.dataclass
class Settings:
    seeds: int = 3
    claims: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7)
    runs: Path = Path("runs/repro")
    quick: bool = False
    workers: int = 0
    docs: Path = Path("docs/repro")
    report: Path = Path("REPRODUCTION.md")
    evolve_steps: int = 0  # steps per evaluation during evolution; 0 = the paper's 5000


    @property
    def scale(self) -> dict[str, dict[str, int]]:
        return QUICK if self.quick else FULL

    def steps(self, task: str) -> int:
        return self.scale[task].get("steps", 5000)

    def starts(self, n: int) -> int:
        return max(2, n // 4) if self.quick else n


def ensure_run(task: str, seed: int, s: Settings) -> tuple[Path, float]:
    """The finished run directory of `task` and `seed` (evolving or resuming it if needed)."""
    from .evolve import main as evolve

    out = run_dir(s, task, seed)
    gens = s.scale[task]["generations"]
    hist = out / "history.csv"
    if hist.is_file() and len(hist.read_text().splitlines()) - 1 >= gens:
        return out, run_wall_seconds(out)
    if (out / "checkpoint.json").is_file():
        code = evolve([f"resume={out}", f"workers={s.workers}"])
    else:
        extra = [f"{k}={v}" for k, v in s.scale[task].items()]
        if s.evolve_steps:
            extra.append(f"steps={s.evolve_steps}")
        code = evolve([f"task={task}", f"seed={seed}", f"out={out}", f"workers={s.workers}",
                       "log.replay_every=10", *extra])
    if code != 0:
        raise UserError(f"evolution of {task} seed {seed} stopped (exit {code}); rerun to resume")
    return out, run_wall_seconds(out)


def run_dir(s: Settings, task: str, seed: int) -> Path:
    return s.runs / f"{task}-seed{seed}"


def run_wall_seconds(run: Path) -> float:
    """Evolution wall time of a run directory (its timing.csv; resumed parts add up)."""
    if not (run / "timing.csv").is_file():
        return float("nan")
    return float(read_history(run, "timing.csv")["wall_s"].sum())


def gen_genome(run: Path, generation: int) -> tuple[int, Genome]:
    """Best genome of `generation` (counted from 0, as in history.csv), or of the last
    generation when the run is shorter."""
    rd = RunDir(run)
    g = min(generation, rd.generations()[-1])
    return g, Genome.load(rd.genome_file(g))


def run_steps(run: Path) -> int:
    """Control steps per evaluation the run was evolved with (its config.yaml)."""
    return int(yaml.safe_load((run / "config.yaml").read_text())["steps"])


def spec_steps(task: str, steps: int) -> TaskSpec:
    return load_spec(task, [f"steps={steps}"])


def evaluate_starts(genome: Genome, spec: TaskSpec, starts: int, seed0: int = 1000):
    return Rollout(spec).run_starts(genome, [seed0 + k for k in range(starts)], trace=True)


def median(xs: list[float]) -> float:
    xs = [x for x in xs if x == x]
    return float(statistics.median(xs)) if xs else float("nan")


def fmt(x: Any, nd: int = 2) -> str:
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


# -- the claims ------------------------------------------------------------------------------

def claim_1(runs: list[Path], s: Settings) -> dict[str, Any]:
    """Obstacle avoidance by generation 35: fast, no collision, coverage >= 70 %."""
    spec = spec_steps("obstacle", s.steps("obstacle"))
    rows = []
    for run in runs:
        h = read_history(run)
        g35, genome35 = gen_genome(run, 35)
        glast, genome_last = gen_genome(run, 10**9)
        res = evaluate_starts(genome_last, spec, s.starts(5))
        res35 = evaluate_starts(genome35, spec, s.starts(5))
        rows.append({
            "run": run.name,
            "best_F1_gen35": float(h["best_task_fitness"][g35]),
            "best_F1_last": float(h["best_task_fitness"][glast]),
            "F1_max": 2 * run_steps(run),
            "last_generation": glast,
            "collisions_gen35": sum(r.collided for r in res35),
            "coverage_gen35": median([coverage(r.trace["pose"], spec.arena) for r in res35]),
            "collisions_last": sum(r.collided for r in res), "starts": len(res),
            "mean_F1_last": float(np.mean([r.fitness for r in res])),
            "coverage_last": median([coverage(r.trace["pose"], spec.arena) for r in res]),
        })
    passed = all(median([r[f"collisions_{g}"] for r in rows]) == 0
                 and median([r[f"coverage_{g}"] for r in rows]) >= 0.70
                 for g in ("gen35", "last"))
    return {"rows": rows, "passed": passed,
            "metric": "best F1 (from history.csv, of F1_max) at generation 35 and the last; the "
                      f"bests of both re-run from {s.starts(5)} starts of {spec.steps} steps: "
                      "collisions and median coverage of the free 5 cm cells. Holds when, for "
                      "generation 35 and the last alike, the median over seeds has no collision "
                      "and covers >= 70 %"}


def claim_2(runs: list[Path], s: Settings) -> dict[str, Any]:
    """Raised deletion probabilities shrink the networks while performance stays."""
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


def claim_3(runs: list[Path], s: Settings) -> dict[str, Any]:
    """Generalisation to the unseen obstacle layout."""
    spec = spec_steps("obstacle_test", s.steps("obstacle"))
    rows = []
    for run in runs:
        _, genome = gen_genome(run, 10**9)
        res = evaluate_starts(genome, spec, s.starts(5))
        rows.append({"run": run.name, "mean_F1": float(np.mean([r.fitness for r in res])),
                     "collisions": sum(r.collided for r in res), "starts": len(res)})
    return {"rows": rows, "passed": None,
            "metric": "last best in obstacle_test: mean F1 and collisions (no threshold)"}


def _light_best(run: Path, s: Settings) -> tuple[int, Genome]:
    return gen_genome(run, s.scale["light"]["generations"] - 1)


def claim_4(runs: list[Path], s: Settings) -> dict[str, Any]:
    """Light seeking: reach and stay (one lamp), closest front lamp (two), follow (moving)."""
    steps = s.steps("light")
    rows = []
    for run in runs:
        g, genome = _light_best(run, s)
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
        })
    ring = np.round(np.arange(0.03, 0.301, 0.005), 3)
    brightest = float(ring[int(np.argmax(light_profile(spec_steps("light", steps), ring)))])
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
                      "hold. For reference: a robot facing the lamp reads the most light (F2's "
                      f"light term is largest) with its centre {brightest * 100:.1f} cm from it"}


def claim_5(runs: list[Path], s: Settings) -> dict[str, Any]:
    """No light: wide curve; ablated proximity synapses: turn on the spot, still seek light."""
    steps = min(s.steps("light"), 2000)
    dark = without_lamps(spec_steps("light", steps))
    rows = []
    for run in runs:
        _, genome = _light_best(run, s)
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


def claim_6(obstacle: list[Path], light: list[Path], s: Settings) -> dict[str, Any]:
    rows = []
    bests = [gen_genome(run, 10 if s.quick else 150) for run in obstacle]
    bests += [_light_best(run, s) for run in light]
    for run, (g, genome) in zip(obstacle + light, bests, strict=True):
        hyst = [x for x in self_excitatory(genome) if x.neuron in genome.hidden]
        rows.append({"run": run.name, "generation": g, "hidden": genome.n_hidden,
                     "synapses": genome.n_synapses,
                     "self_excitatory_hidden": len(hyst),
                     "with_hysteresis": sum(x.bistable is not None for x in hyst)})
    with_h = {t: sum(r["with_hysteresis"] > 0 for r in rows if r["run"].startswith(t))
              for t in ("obstacle", "light")}
    return {"rows": rows, "passed": None,
            "metric": "sizes of the reported bests; hidden neurons with a positive self-loop "
                      "and how many have a bistable (hysteresis) input interval (w > 1; "
                      "structural: whether a run drives the neuron through the interval is not "
                      f"checked). Runs with hysteresis: obstacle {with_h['obstacle']} of "
                      f"{len(obstacle)}, light {with_h['light']} of {len(light)}"}


def claim_7(obstacle: list[Path], light: list[Path], s: Settings) -> dict[str, Any]:
    from .transfer.__main__ import cmd_check

    rows = []
    duration = "8" if s.quick else "30"
    for task, runs in (("light", light), ("obstacle", obstacle)):
        for run in runs:
            if task == "light":
                g, _ = _light_best(run, s)
            else:
                g, _ = gen_genome(run, 10**9)
            rep = cmd_check({"genome": str(RunDir(run).genome_file(g)), "task": task,
                             "port": "virtual", "seed": "7", "duration": duration,
                             "baud": "38400"})
            rows.append({"run": run.name, "sim_fitness": rep["sim"]["fitness"],
                         "sim_fitness_contact_rule": rep["sim"]["fitness_contact_rule"],
                         "sim_saturated_steps": rep["sim"]["saturated_front_steps"],
                         "robot_fitness": rep["robot"]["fitness"],
                         "robot_saturated_steps": rep["robot"]["saturated_front_steps"],
                         "fitness_ratio": rep["fitness_ratio"],
                         "path_divergence_mean_m": rep["path_divergence_m"]["mean"],
                         "overruns": rep["robot"]["overruns"]})
    passed = all(median([r["fitness_ratio"] for r in rows if r["run"].startswith(t)]) >= 0.9
                 for t in ("light", "obstacle"))
    return {"rows": rows, "passed": passed,
            "metric": f"fitness on the virtual Khepera over the serial protocol at 38400 baud "
                      f"/ simulated fitness, {duration} s from one matching start, both scored "
                      "from the readings as a robot must be (F1 ends at the first saturated "
                      "front reading; the contact rule of evolution is shown beside); the median "
                      "over seeds must be >= 0.9 for the light seekers and the obstacle "
                      "avoiders each"}


# -- report ----------------------------------------------------------------------------------

def table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    out = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    out += ["| " + " | ".join(fmt(r.get(k)) for k in keys) + " |" for r in rows]
    return "\n".join(out)


def figures(obstacle: list[Path], light: list[Path], s: Settings) -> list[str]:
    s.docs.mkdir(parents=True, exist_ok=True)
    made = []
    fig_performance(obstacle, "Fig. 1: obstacle avoidance, best F1 per generation",
                    s.docs / "fig1_obstacle.png", 2 * run_steps(obstacle[0]))
    fig_performance(light, "Light seeking, best F2 per generation", s.docs / "fig1_light.png")
    made += ["fig1_obstacle.png", "fig1_light.png"]
    g, genome = gen_genome(obstacle[0], 10 if s.quick else 150)
    fig_network(genome, f"Fig. 2: best obstacle network, generation {g}", s.docs / "fig2.png")
    spec = spec_steps("obstacle", min(s.steps("obstacle"), 2000))
    _, last = gen_genome(obstacle[0], 10**9)
    fig_paths(spec, [r.trace["pose"] for r in evaluate_starts(last, spec, 3, 7000)],
              "Fig. 3: obstacle avoider paths (3 starts, 2000 steps)", s.docs / "fig3.png")
    g, lg = _light_best(light[0], s)
    fig_network(lg, f"Fig. 4: best light-seeking network, generation {g}", s.docs / "fig4.png")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    for ax, task in zip(axes, ("light", "light_two"), strict=True):
        sp = spec_steps(task, min(s.steps("light"), 1500))
        fig_paths(sp, [a.path for a in lamp_approach(lg, sp, 6, seed=8000)],
                  f"Fig. 5: {task} (6 starts)", ax=ax)
    fig.tight_layout()
    fig.savefig(s.docs / "fig5.png", dpi=110)
    made += ["fig2.png", "fig3.png", "fig4.png", "fig5.png"]
    return made


def write_report(s: Settings, results: dict[int, dict], timings: dict[str, float],
                 made: list[str]) -> None:
    titles = {1: "Obstacle avoidance by generation 35 (section 3.1)",
              2: "Raised deletion probabilities shrink the networks (section 3.1)",
              3: "Generalisation to an unseen obstacle layout",
              4: "Light seeking (section 4.2, Fig. 5)",
              5: "No light: wide curve; ablated proximity synapses: turning on the spot",
              6: "Evolved networks are small; hysteresis",
              7: "Transfer to the (virtual) robot"}
    lines = ["# Reproduction report" + (" (QUICK pipeline check, not a result)" if s.quick
                                          else ""), "",
             f"Generated by `python -m ens3_mj.reproduce` on {time.strftime('%Y-%m-%d')} from "
             f"the run directories under `{s.runs}` ({s.seeds} seeds per experiment).", ""]
    if s.evolve_steps:
        lines += [f"**Reduced scale:** evolution evaluated each individual for {s.evolve_steps} "
                  "steps instead of the paper's 5000 (population and generations as in the "
                  "paper); the behaviour metrics below use the steps they state.", ""]
    if timings:
        lines += ["Evolution wall time of each run (sum of its timing.csv; workers=2 unless the "
                  "run's config.yaml says otherwise):", ""]
        lines += [f"- {k}: {v / 60:.1f} min" for k, v in timings.items() if v == v]
        lines.append("")
    for c in sorted(results):
        r = results[c]
        if c not in s.claims:
            r = {**r, "metric": r["metric"] + " (measured by an earlier call)"}
        verdict = {True: "**holds**", False: "**does not hold**", None: "measured"}[r["passed"]]
        lines += [f"## Claim {c}: {titles[c]} — {verdict}", "", f"Metric: {r['metric']}.", "",
                  table(r["rows"]), ""]
    lines += ["## Figures", ""] + [f"![{m}]({s.docs.as_posix()}/{m})" for m in made]
    notes = s.docs / "discussion.md"  # hand-written reading of the numbers, kept across reruns
    if notes.is_file():
        lines += ["", notes.read_text().rstrip()]
    atomic_write_text(s.report, "\n".join(lines) + "\n")
    atomic_write_text(s.docs / "results.json", json.dumps(results, indent=1, default=str))


def parse(argv: list[str]) -> Settings:
    s = Settings()
    for a in argv:
        if "=" not in a:
            raise UserError(f"argument {a!r} is not key=value; see --help")
        k, v = a.split("=", 1)
        if k in ("seeds", "workers", "evolve_steps", "claims") and not all(
                x.strip().isdigit() for x in v.split(",")):
            raise UserError(f"{k}={v!r}: give " + ("comma-separated claim numbers, e.g. "
                            "claims=1,4" if k == "claims" else "a whole number, e.g. seeds=3"))
        if k == "seeds":
            s.seeds = int(v)
        elif k == "claims":
            s.claims = tuple(int(x) for x in v.split(","))
        elif k == "runs":
            s.runs = Path(v)
        elif k == "quick":
            s.quick = v.lower() in ("1", "true", "yes")
        elif k == "workers":
            s.workers = int(v)
        elif k == "docs":
            s.docs = Path(v)
        elif k == "report":
            s.report = Path(v)
        elif k == "evolve_steps":
            s.evolve_steps = int(v)
        else:
            raise UserError(f"unknown key {k!r}; use seeds, claims, runs, quick, workers, docs, "
                            "report, evolve_steps")
    if s.quick and "runs" not in " ".join(argv):
        s.runs = Path("runs/repro-quick")
    if s.quick and "report" not in " ".join(argv):
        s.report = Path("REPRODUCTION-quick.md")
        s.docs = Path("runs/repro-quick/docs") if "docs" not in " ".join(argv) else s.docs
    bad = [c for c in s.claims if c not in range(1, 8)]
    if bad or s.seeds < 1:
        raise UserError(f"claims must be among 1..7 and seeds >= 1 (got {s.claims}, {s.seeds})")
    return s


def main(argv: list[str]) -> int:
    if wants_help(argv):
        return print_help(__doc__, "obstacle", heading=(
            "Each experiment runs with its task's defaults (tasks/obstacle.yaml, "
            "tasks/light.yaml; see python -m ens3_mj.evolve task=light --help):"))
    s = parse(argv)
    timings: dict[str, float] = {}
    obstacle, light = [], []
    need_obstacle = any(c in s.claims for c in (1, 2, 3, 6, 7))
    need_light = any(c in s.claims for c in (4, 5, 6, 7))
    for seed in range(s.seeds):
        if need_obstacle:
            run, t = ensure_run("obstacle", seed, s)
            obstacle.append(run)
            timings[f"obstacle seed {seed}"] = t
        if need_light:
            run, t = ensure_run("light", seed, s)
            light.append(run)
            timings[f"light seed {seed}"] = t
    results: dict[int, dict] = {}
    cached = s.docs / "results.json"
    names = {t: [run_dir(s, t, k).as_posix() for k in range(s.seeds)]
             for t in ("obstacle", "light")}
    used = {c: names["obstacle"] if c <= 3 else names["light"] if c <= 5
            else names["obstacle"] + names["light"] for c in range(1, 8)}
    if cached.is_file():  # claims measured by an earlier call on the same runs are kept
        try:
            earlier = json.loads(cached.read_text())
        except json.JSONDecodeError:
            raise UserError(f"{cached} is not valid JSON; delete it and measure every claim "
                            "again (claims=1,2,3,4,5,6,7)") from None
        for k, v in earlier.items():
            if v.get("runs") == used[int(k)]:
                results[int(k)] = v
            elif int(k) not in s.claims:
                print(f"claim {k}: measured on other runs earlier; left out (add it to claims=)",
                      file=sys.stderr)
    funcs = {1: lambda: claim_1(obstacle, s), 2: lambda: claim_2(obstacle, s),
             3: lambda: claim_3(obstacle, s), 4: lambda: claim_4(light, s),
             5: lambda: claim_5(light, s), 6: lambda: claim_6(obstacle, light, s),
             7: lambda: claim_7(obstacle, light, s)}
    for c in s.claims:
        t0 = time.perf_counter()
        results[c] = {**funcs[c](), "runs": used[c]}
        print(f"claim {c}: {results[c]['passed']} ({time.perf_counter() - t0:.0f} s)",
              file=sys.stderr)
    s.docs.mkdir(parents=True, exist_ok=True)
    made = figures(obstacle, light, s) if obstacle and light else []
    if not made:
        made = sorted(p.name for p in s.docs.glob("fig*.png"))
    write_report(s, results, timings, made)
    print(f"wrote {s.report}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    run_cli(main)
