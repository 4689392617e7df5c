"""`python -m ens3_mj.compare [key=value ...]`: ENS3 beside NEAT and CMA-ES on the same tasks.

    python -m ens3_mj.compare                                   # 3 algorithms x 3 seeds x 2 tasks
    python -m ens3_mj.compare out=cmp seeds=0,1,2,3,4 transfer=0
    python -m ens3_mj.compare out=/tmp/tiny steps=60 generations=2 population=4 starts=2
    python -m ens3_mj.compare out=cmp horizons=5000,20000 transfer_starts=10 transfer=10

Every key=value not in the table below goes to each evolve run (e.g. steps=, generations=,
population=).

The rules that make the comparison fair are in docs/algorithm.md ("Comparing algorithms"): the
same evaluations (population x generations), the ENS3 run's episode seeds for NEAT and CMA-ES
of the same seed (episodes_from), the same fitness, costs, weight bounds and biases.

The final best of each run (the best of its last generation) is measured for the claims with
the factor study's measures (ens3_mj.study.measured, the same code path as STUDY.md): coverage
at two horizons and collisions from fresh starts, bistable elements in the best of every
generation, light ring radius and direction of travel, dark turning radius intact and
ablated, and the fitness ratio on the virtual Khepera (the twin robot) from several starts.
The measure settings default to the `measure:` block of tasks/_study.yaml; the keys starts=,
horizons=, dark_starts=, dark_steps=, transfer= and transfer_starts= override them. Each
measurement is cached in the run folder (compare_metrics.json) and reused while the settings
and the run's last generation are the same, so a rerun on finished runs neither evolves nor
measures again.

Writes DIR/COMPARISON.md (with DIR/discussion.md appended when there is one: a hand-written
reading of the numbers, kept across reruns), DIR/comparison.json, DIR/fig_fitness.png and
DIR/fig_size.png.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import progress
from .cli import Key, dataclass_keys, emit, key_table, parse_keys, settings_of, wants_help
from .errors import UserError, run_cli
from .rundir import RunDir

ALGORITHM_ORDER = ("ens3", "neat", "cmaes")
COLORS = {"ens3": "tab:blue", "neat": "tab:orange", "cmaes": "tab:green"}
#: The measurement of a run's final best, cached in its folder (study's cache format).
METRICS_FILE = "compare_metrics.json"
DISCUSSION = "discussion.md"


@dataclass
class Args:
    out: Path = Path("comparison")
    tasks: list[str] = field(default_factory=lambda: ["obstacle", "light"])
    algorithms: list[str] = field(default_factory=lambda: list(ALGORITHM_ORDER))
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    workers: int = 0
    # the measure settings: None takes the value of tasks/_study.yaml's measure: block
    starts: int | None = None
    horizons: list[int] | None = None
    dark_starts: int | None = None
    dark_steps: int | None = None
    transfer: float | None = None
    transfer_starts: int | None = None
    overrides: list[str] = field(default_factory=list)
    command: str = "python -m ens3_mj.compare"


def _known_tasks() -> list[str]:
    from .config import known_tasks

    return known_tasks()


def _algorithms() -> tuple[str, ...]:
    from .algorithms import ALGORITHMS

    return tuple(ALGORITHMS)


KEYS = dataclass_keys(
    Args,
    Key("out", Path, help="where the runs (DIR/runs/TASK-ALGORITHM-seedS) and the report go; "
        "finished runs there are reused, stopped ones resumed"),
    Key("tasks", str, help="tasks (their own generations and steps)", many=True,
        choices=_known_tasks),
    Key("algorithms", str, help="algorithms (ens3 among them)", many=True, choices=_algorithms),
    Key("seeds", int, help="master seeds (at least 3 for an interquartile range)", many=True,
        lo=0),
    Key("workers", int, help="evaluation processes per run (0 = one per core)", lo=0),
    Key("starts", int, help="fresh starts per final best for coverage and collisions "
        "(measure.starts) and for the light ring (measure.light_starts)", lo=1,
        shown="measure.starts of tasks/_study.yaml", example="10"),
    Key("horizons", int, help="the two step counts at which coverage is read (one episode "
        "of the longer per start, on after a contact)", many=True, lo=1,
        shown="measure.horizons", example="5000,20000"),
    Key("dark_starts", int, help="light: starts in the dark for the turning radius, intact "
        "and without the proximity synapses", lo=1, shown="measure.dark_starts", example="3"),
    Key("dark_steps", int, help="light: steps of each dark episode", lo=1,
        shown="measure.dark_steps", example="2000"),
    Key("transfer", float, help="seconds of each virtual-Khepera check (the twin robot) for "
        "the transfer ratio (measure.transfer_duration; 0: not measured)", lo=0.0,
        shown="measure.transfer_duration", example="10"),
    Key("transfer_starts", int, help="virtual-Khepera checks per final best, from as many "
        "starts: median and 10-90 % spread of the ratio (0: not measured)",
        lo=0, shown="measure.transfer_starts", example="10"),
)
#: Keys compare sets itself for each run.
PER_RUN = ("task", "seed", "algorithm", "resume", "episodes_from", "log")


def parse_args(argv: list[str]) -> Args:
    """The declared keys; every other key=value goes to each evolve run."""
    parsed = parse_keys(argv, KEYS, hint="see python -m ens3_mj.compare --help", extra=True)
    for arg in parsed.extra:
        key = arg.split("=", 1)[0]
        if key in PER_RUN:
            raise UserError(f"{key}= is set by compare for each run; use tasks=, seeds=, "
                            "algorithms= instead")
    h = parsed.values["horizons"]
    if h is not None and (len(h) != 2 or h[0] >= h[1]):
        raise UserError(f"horizons={','.join(map(str, h))} must be two step counts, the "
                        "shorter first; give e.g. horizons=5000,20000")
    return settings_of(Args, parsed, overrides=parsed.extra,
                       command=shlex.join(["python", "-m", "ens3_mj.compare", *argv]))


def measure_block() -> dict[str, Any]:
    """The measure settings of the factor study (tasks/_study.yaml's `measure:` block)."""
    from .paths import tasks_dir
    from .study import load_grid, measure_settings

    return measure_settings(load_grid(tasks_dir() / "_study.yaml"), {})


def measure_of(a: Args) -> dict[str, Any]:
    """The study's measure settings with compare's keys applied: starts= sets the fresh starts
    of coverage and of the light ring; transfer=0 or transfer_starts=0 measures no transfer."""
    m = measure_block()
    if a.starts is not None:
        m["starts"] = m["light_starts"] = int(a.starts)
    if a.horizons is not None:
        m["horizons"] = [int(x) for x in a.horizons]
    for key in ("dark_starts", "dark_steps", "transfer_starts"):
        if getattr(a, key) is not None:
            m[key] = int(getattr(a, key))
    if a.transfer is not None:
        m["transfer_duration"] = float(a.transfer)
    if not m["transfer_starts"] or not m["transfer_duration"]:
        m["transfer_starts"], m["transfer_duration"] = 0, 0.0  # one spelling of "none"
    return m


# -- running -------------------------------------------------------------------------------

def run_name(task: str, algorithm: str, seed: int) -> str:
    return f"{task}-{algorithm}-seed{seed}"


def _status(run: Path) -> tuple[int, int] | None:
    """(generations done, generations wanted) of an existing run, None when there is none."""
    rd = RunDir(run)
    if not rd.checkpoint.is_file():
        return None
    cfg = rd.load_config()
    return int(rd.load_checkpoint()["generation"]), int(cfg["generations"])


def _check_reusable(run: Path, task: str, algorithm: str, seed: int,
                    overrides: list[str]) -> None:
    """A run folder is reused only when it was made with these very settings."""
    from omegaconf import OmegaConf

    from .config import compose, to_dict

    have = RunDir(run).load_config()
    want = to_dict(compose(task, [f"seed={seed}", f"algorithm={algorithm}", *overrides]))
    for key in ("task", "seed", "algorithm", "steps", "population", "generations", "costs",
                "variation", "schedule", "selection", "neat", "cmaes", "robot", "arena",
                "fitness"):
        if OmegaConf.to_yaml(OmegaConf.create({"v": have.get(key)})) != \
                OmegaConf.to_yaml(OmegaConf.create({"v": want.get(key)})):
            raise UserError(f"{run} was made with a different {key}; remove it or choose "
                            "another out=DIR")


def ensure_run(a: Args, task: str, algorithm: str, seed: int, ens3_run: Path | None) -> Path:
    """Run (or resume, or reuse) one evolve run in its own process; return its folder."""
    run = a.out / "runs" / run_name(task, algorithm, seed)
    status = _status(run)
    base = [sys.executable, "-m", "ens3_mj.evolve"]
    if status is not None:
        _check_reusable(run, task, algorithm, seed, a.overrides)
        done, wanted = status
        if done >= wanted:
            print(f"reusing {run} ({done} generations)", flush=True)
            return run
        cmd = [*base, f"resume={run}", f"workers={a.workers}"]
        print(f"resuming {run} at generation {done}", flush=True)
    else:
        cmd = [*base, f"task={task}", f"seed={seed}", f"algorithm={algorithm}", f"out={run}",
               "log=none", f"workers={a.workers}", *a.overrides]
        if ens3_run is not None:
            cmd.append(f"episodes_from={ens3_run}")
        print(f"running {run}", flush=True)
    run.parent.mkdir(parents=True, exist_ok=True)
    log = run.parent / f"{run.name}.log"
    with log.open("a") as fh:
        rc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT).returncode
    if rc != 0:
        tail = log.read_text().strip().splitlines()[-1:] or ["(no output)"]
        raise UserError(f"{run.name} failed (exit {rc}): {tail[0]}; see {log}")
    return run


# -- measuring -----------------------------------------------------------------------------

def claim_metrics(run: Path, experiment: str, m: dict[str, Any]) -> dict[str, Any]:
    """The study's claim metrics of the run's final best (the best of its last generation),
    from compare_metrics.json when measured with `m` on that generation; the bistable
    elements of every generation's best (element_history, no rollouts) for both experiments."""
    from .analysis import element_history
    from .study import bistable_summary, cached_metrics, measured

    if cached_metrics(run, experiment, m, METRICS_FILE) is not None:
        print(f"reusing the measurement of {run.name}", flush=True)
    else:
        print(f"measuring {run.name}", flush=True)
    out = dict(measured(run, experiment, m, file=METRICS_FILE))
    if "bistable_generations" not in out:  # the study measures them for obstacle runs only
        out.update(bistable_summary(element_history(run)))
    return out


def run_summary(run: Path, task: str, algorithm: str, seed: int, m: dict[str, Any]
                ) -> dict[str, Any]:
    rd = RunDir(run)
    cfg = rd.load_config()
    hist = rd.read_history()
    evals = np.cumsum([r.evaluations for r in hist]).tolist()
    budget = int(cfg["population"]) * int(cfg["generations"])
    best = [r.best_fitness for r in hist]
    within = [b for b, e in zip(best, evals, strict=True) if e <= budget] or best[:1]
    return {
        "run": run.name, "task": task, "experiment": str(cfg["experiment"]),
        "algorithm": algorithm, "seed": seed,
        "population": int(cfg["population"]), "generations": int(cfg["generations"]),
        "steps": int(cfg["steps"]),
        "budget": budget, "evaluations": evals[-1], "cum_evaluations": evals,
        "best_fitness": best, "best_hidden": [r.best_hidden for r in hist],
        "best_synapses": [r.best_synapses for r in hist],
        "mean_hidden": [r.mean_hidden for r in hist],
        "mean_synapses": [r.mean_synapses for r in hist],
        "best_within_budget": max(within), "last_best_within_budget": within[-1],
        "wall_s": rd.wall_seconds(),
        "claims": claim_metrics(run, str(cfg["experiment"]), m),
    }


# -- report --------------------------------------------------------------------------------

def _q(values: list[float]) -> tuple[float, float, float]:
    v = np.asarray([x for x in values if x == x], dtype=float)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return float(med), float(q1), float(q3)


def _fmt(values: list[float], digits: int = 1) -> str:
    med, q1, q3 = _q(values)
    if med != med:
        return "n/m"
    return f"{med:.{digits}f} [{q1:.{digits}f}, {q3:.{digits}f}]"


def curve(s: dict[str, Any], grid: np.ndarray) -> np.ndarray:
    """The run's best-of-generation fitness at each evaluation count of `grid` (the last
    generation finished by then; NaN before the first)."""
    evals = np.asarray(s["cum_evaluations"])
    best = np.asarray(s["best_fitness"])
    idx = np.searchsorted(evals, grid, side="right") - 1
    return np.where(idx >= 0, best[np.clip(idx, 0, None)], np.nan)


def figures(summaries: list[dict[str, Any]], a: Args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = a.tasks
    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), squeeze=False)
    for ax, task in zip(axes[0], tasks, strict=True):
        runs = [s for s in summaries if s["task"] == task]
        grid = np.linspace(0, max(s["budget"] for s in runs), 200)
        for algo in a.algorithms:
            mine = [s for s in runs if s["algorithm"] == algo]
            if not mine:
                continue
            ys = np.array([curve(s, grid) for s in mine])
            with np.errstate(all="ignore"):
                ok = ~np.isnan(ys).all(axis=0)
                q1, med, q3 = (np.full(grid.shape, np.nan) for _ in range(3))
                q1[ok], med[ok], q3[ok] = np.nanpercentile(ys[:, ok], [25, 50, 75], axis=0)
            ax.plot(grid, med, color=COLORS.get(algo), label=f"{algo} (n={len(mine)})")
            ax.fill_between(grid, q1, q3, color=COLORS.get(algo), alpha=0.25, lw=0)
        ax.set_title(f"{task}: best of generation (median, IQR over seeds)")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("fitness")
        ax.legend()
    fig.tight_layout()
    fig.savefig(a.out / "fig_fitness.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(2, len(tasks), figsize=(6 * len(tasks), 6), squeeze=False)
    for col, task in enumerate(tasks):
        for row, key in enumerate(("best_hidden", "best_synapses")):
            ax = axes[row][col]
            for algo in a.algorithms:
                mine = [s for s in summaries if s["task"] == task and s["algorithm"] == algo]
                if not mine:
                    continue
                n = min(len(s[key]) for s in mine)
                ys = np.array([s[key][:n] for s in mine], dtype=float)
                ax.plot(np.arange(n), np.median(ys, axis=0), color=COLORS.get(algo), label=algo)
                ax.fill_between(np.arange(n), *np.percentile(ys, [25, 75], axis=0),
                                color=COLORS.get(algo), alpha=0.2, lw=0)
            ax.set_title(f"{task}: {key.replace('_', ' ')} (median, IQR)")
            ax.set_xlabel("generation")
            ax.legend()
    fig.tight_layout()
    fig.savefig(a.out / "fig_size.png", dpi=110)
    plt.close(fig)


#: The claim columns per experiment: (key in the metrics, heading, digits).
CLAIMS = {
    "obstacle": [("best_F1", "F1 of the final best", 0), ("coverage_short", "coverage {h0}", 2),
                 ("coverage_long", "coverage {h1}", 2), ("collisions", "collisions / {n}", 0),
                 ("clearance_m", "wall distance m", 3),
                 ("backwards_obstacle", "backwards share", 2)],
    "light": [("best_F2", "F2 of the final best", 0), ("ring_radius_m", "light ring radius m", 3),
              ("reach_fraction", "reach fraction", 2), ("backwards_light", "backwards share", 2),
              ("dark_radius_m", "dark radius m", 3),
              ("ablated_dark_radius_m", "dark radius ablated m", 3)],
}
BISTABLE = [("bistable_last", "bistable (final best)", 0),
            ("bistable_generations", "gens with bistable", 2),
            ("bistable_persistence", "longest persistence (gens)", 0),
            ("bistable_population", "population share", 2)]


def _claim_columns(experiment: str, m: dict[str, Any]) -> list[tuple[str, str, int]]:
    cols = [*CLAIMS[experiment], *BISTABLE]
    if experiment == "obstacle":
        cols.append(("bistable_driven", "driven through hysteresis", 0))
    cols.append((f"transfer_{experiment}", "transfer ratio", 2))
    h0, h1 = m["horizons"]
    return [(k, h.format(h0=h0, h1=h1, n=m["starts"]), d) for k, h, d in cols]


def _num(v: Any, digits: int) -> str:
    if v is None or (isinstance(v, float) and v != v):
        return "n/m"
    return f"{float(v):.{digits}f}"


def _seeds(values: list[Any], digits: int) -> str:
    """The median over seeds and, in brackets, each seed's value (seed order)."""
    med = _q([float(v) for v in values if v is not None])[0]
    if med != med:
        return "n/m"
    each = ", ".join(_num(v, digits) for v in values)
    return f"{_num(med, digits)} ({each})" if len(values) > 1 else _num(med, digits)


def _scale(summaries: list[dict[str, Any]], tasks: list[str]) -> list[str]:
    out = []
    for task in tasks:
        runs = [s for s in summaries if s["task"] == task]
        if runs:
            r = runs[0]
            ens3 = [s["evaluations"] for s in runs if s["algorithm"] == "ens3"]
            more = (f" (ENS3 used {_fmt(ens3, 0)} with its fluctuating population)"
                    if ens3 else "")
            out.append(f"{task}: population {r['population']} x {r['generations']} generations "
                       f"x {r['steps']} steps, a budget of {r['budget']} evaluations per run"
                       f"{more}")
    return out


def measure_text(m: dict[str, Any]) -> str:
    """The measure settings as the report states them."""
    h0, h1 = m["horizons"]
    transfer = (f"median robot/simulation fitness ratio over {m['transfer_starts']} "
                f"virtual-Khepera checks (the twin robot) of {m['transfer_duration']:g} s, "
                "each from its own start (per run also the 10-90 % spread)"
                if m["transfer_starts"] else "not measured (transfer=0)")
    return (f"coverage of the free 5 cm cells at {h0} and {h1} steps and collisions from "
            f"{m['starts']} fresh starts (one episode of {h1} steps per start that runs on "
            "after a contact; wall distance and backwards share from the same episodes); "
            "bistable elements = positive self-loops with w > 1 and two- and three-neuron "
            "loops with gain > 1 (analysis.bistable_elements) in the best of every generation: "
            "in the final best, the share of generations whose best holds one, the longest "
            "run of generations one element stays, the share of the last population holding "
            "one (ENS3 only: the NEAT and CMA-ES checkpoints hold no population of networks); "
            f"light ring radius = median over {m['light_starts']} starts of the mean lamp "
            f"distance in the second half; dark radius = median turning radius over "
            f"{m['dark_starts']} starts of {m['dark_steps']} steps without a lamp, intact and "
            f"with the proximity synapses removed; transfer = {transfer}")


def report(summaries: list[dict[str, Any]], a: Args, m: dict[str, Any], started: str,
           elapsed: float) -> str:
    from .runinfo import cpu_model

    lines = ["# ENS3, NEAT and CMA-ES on the same tasks", "",
             "**Scale:** " + "; ".join(_scale(summaries, a.tasks)) + f". Seeds "
             f"{', '.join(map(str, a.seeds))}; algorithms {', '.join(a.algorithms)} "
             f"({len(summaries)} runs).", "",
             f"**Command:** `{a.command}`", "",
             f"Written on {started} ({cpu_model()}, {os.cpu_count()} cores). Runs: "
             f"`{a.out / 'runs'}`; settings passed to every run: "
             f"{' '.join(a.overrides) or 'none (the tasks defaults)'}.", "",
             "**Measure settings** (tasks/_study.yaml's `measure:` block, the study's, with "
             "this command's starts=, horizons=, dark_starts=, dark_steps=, transfer=, "
             f"transfer_starts=): `{json.dumps(m, sort_keys=True)}`. Every final best (the best "
             "of the run's last generation, genomes/gen_LAST.json, as STUDY.md measures it) is "
             "measured with ens3_mj.study's measures: " + measure_text(m) + ".", "",
             "Fairness (docs/algorithm.md, \"Comparing algorithms\"): every algorithm gets the "
             "same budget of population x generations evaluations (ENS3's population "
             "fluctuates about its target, so it uses a few more or fewer: the evaluations "
             "column; the budget columns read every curve at the budget), NEAT and CMA-ES "
             "of seed S are evaluated on the episode seeds (start poses, sensor and motion "
             "noise) of the ENS3 run of seed S, "
             "and all three see the same fitness, costs, weight bound and biases.", "",
             "NEAT: neat-python 2.0.0 (`neat:` section). CMA-ES: cmaes 0.13.1 over a fixed, "
             "fully recurrent network (`cmaes:` section; inputs feed every output and hidden "
             "neuron, which all feed each other).", "",
             "## Best fitness against evaluations", "",
             "Best of each generation (one episode per evaluation, the generation's episode "
             "seed; history.csv) against the cumulative evaluations: median and interquartile "
             "range over seeds.", "",
             "![best fitness against evaluations](fig_fitness.png)", "",
             "## Network size over generations", "",
             "Hidden neurons and synapses of the best of each generation: median and "
             "interquartile range over seeds.", "",
             "![network size over generations](fig_size.png)", ""]
    for task in a.tasks:
        runs = [s for s in summaries if s["task"] == task]
        if not runs:
            continue
        exp = runs[0]["experiment"]
        algos = [x for x in a.algorithms if any(s["algorithm"] == x for s in runs)]
        lines += [f"## {task}", "", "### Fitness, size and cost", "",
                  "Medians over seeds with [first, third quartile]; hidden and synapses of the "
                  "final best; wall time = evolution (timing.csv); measure time = what measuring "
                  "the claim metrics below took when it was done (a rerun reuses "
                  "compare_metrics.json).", "",
                  "| algorithm | runs | evaluations | budget | best within budget | last best "
                  "within budget | hidden | synapses | wall time per run (s) | measure time "
                  "per run (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
        for algo in algos:
            mine = [s for s in runs if s["algorithm"] == algo]
            lines.append("| " + " | ".join([
                algo, str(len(mine)), _fmt([s["evaluations"] for s in mine], 0),
                str(mine[0]["budget"]), _fmt([s["best_within_budget"] for s in mine]),
                _fmt([s["last_best_within_budget"] for s in mine]),
                _fmt([s["best_hidden"][-1] for s in mine], 0),
                _fmt([s["best_synapses"][-1] for s in mine], 0),
                _fmt([s["wall_s"] for s in mine], 0),
                _fmt([s["claims"].get(f"measure_s_{exp}", math.nan) for s in mine], 0)]) + " |")
        cols = _claim_columns(exp, m)
        lines += ["", "### Claim metrics of the final bests", "",
                  "Median over seeds (each seed's value in brackets, seeds "
                  f"{', '.join(str(s['seed']) for s in runs if s['algorithm'] == algos[0])}); "
                  "n/m: not measured.", "",
                  "| algorithm | runs | " + " | ".join(h for _, h, _ in cols) + " |",
                  "|---|---|" + "---|" * len(cols)]
        for algo in algos:
            mine = [s for s in runs if s["algorithm"] == algo]
            lines.append(f"| {algo} | {len(mine)} | " + " | ".join(
                _seeds([s["claims"].get(k) for s in mine], d) for k, _, d in cols) + " |")
        lines += ["", "### Per run", "",
                  "| run | evaluations | best within budget | hidden | synapses | "
                  + " | ".join(h for _, h, _ in cols) + " | transfer 10-90 % | wall s | "
                  "measure s |", "|---|---|---|---|---|" + "---|" * len(cols) + "---|---|---|"]
        for s in runs:
            c = s["claims"]
            spread = c.get(f"transfer_{exp}_p10_p90") or [math.nan, math.nan]
            lines.append(
                f"| {s['run']} | {s['evaluations']} | {s['best_within_budget']:.1f} | "
                f"{s['best_hidden'][-1]} | {s['best_synapses'][-1]} | "
                + " | ".join(_num(c.get(k), d) for k, _, d in cols)
                + f" | {_num(spread[0], 2)}-{_num(spread[1], 2)} | {s['wall_s']:.0f} | "
                f"{_num(c.get(f'measure_s_{exp}'), 0)} |")
        lines.append("")
    total = sum(s["wall_s"] for s in summaries)
    measuring = sum(s["claims"].get(f"measure_s_{s['experiment']}", 0.0) for s in summaries)
    lines += [f"Evolution wall time of all {len(summaries)} runs: {total:.0f} s "
              f"({total / 3600:.2f} h); measuring their final bests took {measuring:.0f} s "
              f"when it was done; this compare command took {elapsed:.0f} s in all (reused "
              "runs and measurements cost nothing).", ""]
    notes = a.out / DISCUSSION  # the hand-written reading of the numbers, kept across reruns
    if notes.is_file():
        lines += [notes.read_text().rstrip(), ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if wants_help(argv):
        m = measure_block()
        emit(__doc__.rstrip() + "\n\n" + key_table(KEYS) + "\n\nmeasure settings by default "
             "(tasks/_study.yaml measure:): " + ", ".join(f"{k}={v}" for k, v in m.items()))
        return 0  # ends quietly in a pipe (| head)
    from .ens3.genome import atomic_write_text

    a = parse_args(argv)
    m = measure_of(a)  # the grid file read before anything runs
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    t0 = time.perf_counter()
    algos = sorted(a.algorithms, key=lambda x: ALGORITHM_ORDER.index(x))
    if "ens3" not in algos:
        raise UserError("algorithms= must include ens3: NEAT and CMA-ES take its episode seeds")
    a.out.mkdir(parents=True, exist_ok=True)
    summaries = []
    combos = [(task, seed, algo) for task in a.tasks for seed in a.seeds for algo in algos]
    ens3_run = None
    for task, seed, algo in progress.track(combos, "compare", "runs"):
        # ens3 comes first for each task and seed: the others take its episode seeds
        run = ensure_run(a, task, algo, seed, ens3_run if algo != "ens3" else None)
        if algo == "ens3":
            ens3_run = run
        summaries.append(run_summary(run, task, algo, seed, m))
    figures(summaries, a)
    atomic_write_text(a.out / "comparison.json", json.dumps(
        {"command": a.command, "measure": m, "runs": summaries}, indent=1) + "\n")
    atomic_write_text(a.out / "COMPARISON.md", report(summaries, a, m, started,
                                                      time.perf_counter() - t0))
    print(f"wrote {a.out / 'COMPARISON.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    run_cli(main)
