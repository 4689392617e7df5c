"""`python -m ens3_mj.compare [key=value ...]`: ENS3 beside NEAT and CMA-ES on the same tasks.

    python -m ens3_mj.compare                                   # 3 algorithms x 3 seeds x 2 tasks
    python -m ens3_mj.compare out=cmp seeds=0,1,2,3,4 transfer=0
    python -m ens3_mj.compare out=/tmp/tiny steps=60 generations=2 population=4 starts=2

Every key=value not in the table below goes to each evolve run (e.g. steps=, generations=,
population=).

The rules that make the comparison fair are in docs/algorithm.md ("Comparing algorithms"): the
same evaluations (population x generations), the ENS3 run's episode seeds for NEAT and CMA-ES
of the same seed (episodes_from), the same fitness, costs, weight bounds and biases.
Writes DIR/COMPARISON.md, DIR/comparison.json, DIR/fig_fitness.png and DIR/fig_size.png.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .cli import Key, dataclass_keys, emit, key_table, parse_keys, settings_of, wants_help
from .errors import UserError, run_cli
from .rundir import RunDir

ALGORITHM_ORDER = ("ens3", "neat", "cmaes")
COLORS = {"ens3": "tab:blue", "neat": "tab:orange", "cmaes": "tab:green"}
METRIC_SEED = 10_000  # fresh starts for the claim metrics: seeds never drawn in evolution?
# (episode seeds are uniform in [0, 2^31 - 1), so 10000.. is as fresh as any other range)


@dataclass
class Args:
    out: Path = Path("comparison")
    tasks: list[str] = field(default_factory=lambda: ["obstacle", "light"])
    algorithms: list[str] = field(default_factory=lambda: list(ALGORITHM_ORDER))
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    workers: int = 0
    starts: int = 10
    transfer: float = 30.0
    overrides: list[str] = field(default_factory=list)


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
    Key("starts", int, help="fresh starts for the claim metrics of each final best", lo=1),
    Key("transfer", float, help="seconds on the virtual Khepera for the transfer ratio "
        "(0: not measured)", lo=0.0),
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
    return settings_of(Args, parsed, overrides=parsed.extra)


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

def claim_metrics(run: Path, task: str, a: Args) -> dict[str, Any]:
    """The claim metrics ens3_mj.analysis offers, for the run's final best (best.json)."""
    from .analysis import coverage, lamp_approach, self_excitatory
    from .config import TaskSpec
    from .evaluation import Rollout

    rd = RunDir(run)
    cfg = rd.load_config()
    spec = TaskSpec.from_config(cfg)
    genome = rd.best()
    hyst = [x for x in self_excitatory(genome) if x.neuron in genome.hidden]
    out: dict[str, Any] = {"hidden": genome.n_hidden, "synapses": genome.n_synapses,
                           "self_excitatory_hidden": len(hyst),
                           "bistable_hidden": sum(x.bistable is not None for x in hyst)}
    seeds = [METRIC_SEED + k for k in range(a.starts)]
    if spec.experiment == "obstacle":
        res = Rollout(spec).run_starts(genome, seeds, trace=True)
        out.update({"fresh_mean_fitness": float(np.mean([r.fitness for r in res])),
                    "collisions": int(sum(r.collided for r in res)), "starts": len(res),
                    "coverage": float(np.median([coverage(r.trace["pose"], spec.arena)
                                                 for r in res]))})
    else:
        res = Rollout(spec).run_starts(genome, seeds)
        app = lamp_approach(genome, spec, a.starts, seed=METRIC_SEED)
        out.update({"fresh_mean_fitness": float(np.mean([r.fitness for r in res])),
                    "starts": len(app),
                    "reach_fraction": sum(x.reached for x in app) / len(app),
                    "mean_dist_2nd_half_m": float(np.mean([x.mean_distance_second_half
                                                           for x in app]))})
    out["transfer_ratio"] = math.nan
    if a.transfer > 0 and task in ("obstacle", "light"):
        from .transfer.check import check

        rep = check(rd.best_file, task, port="virtual", seed=7, duration=a.transfer,
                    baud=38400)
        out["transfer_ratio"] = float(rep.fitness_ratio)
    return out


def run_summary(run: Path, task: str, algorithm: str, seed: int, a: Args) -> dict[str, Any]:
    rd = RunDir(run)
    cfg = rd.load_config()
    hist = rd.read_history()
    evals = np.cumsum([r.evaluations for r in hist]).tolist()
    budget = int(cfg["population"]) * int(cfg["generations"])
    best = [r.best_fitness for r in hist]
    within = [b for b, e in zip(best, evals, strict=True) if e <= budget] or best[:1]
    return {
        "run": run.name, "task": task, "algorithm": algorithm, "seed": seed,
        "budget": budget, "evaluations": evals[-1], "cum_evaluations": evals,
        "best_fitness": best, "best_hidden": [r.best_hidden for r in hist],
        "best_synapses": [r.best_synapses for r in hist],
        "mean_hidden": [r.mean_hidden for r in hist],
        "mean_synapses": [r.mean_synapses for r in hist],
        "best_within_budget": max(within), "last_best_within_budget": within[-1],
        "wall_s": rd.wall_seconds(),
        "claims": claim_metrics(run, task, a),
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


def report(summaries: list[dict[str, Any]], a: Args, started: str, elapsed: float) -> str:
    from .bench import cpu_model

    lines = ["# ENS3, NEAT and CMA-ES on the same tasks", "",
             f"Written by `python -m ens3_mj.compare` ({started}; {cpu_model()}, {os.cpu_count()} "
             f"cores). Runs: `{a.out / 'runs'}`; tasks {', '.join(a.tasks)}; seeds "
             f"{', '.join(map(str, a.seeds))}; extra settings: "
             f"{' '.join(a.overrides) or 'none (the tasks defaults)'}.", "",
             "Fairness (docs/algorithm.md, \"Comparing algorithms\"): every algorithm gets the "
             "same budget of population x generations evaluations (ENS3's population "
             "fluctuates at or above its target, so it uses a few more; the budget columns "
             "read every curve at the budget), NEAT and CMA-ES of seed S are evaluated on the "
             "episode seeds (start poses, sensor and motion noise) of the ENS3 run of seed S, "
             "and all three see the same fitness, costs, weight bound and biases.", "",
             "NEAT: neat-python 2.0.0 (`neat:` section). CMA-ES: cmaes 0.13.1 over a fixed, "
             "fully recurrent network (`cmaes:` section; inputs feed every output and hidden "
             "neuron, which all feed each other).", "",
             "![best fitness against evaluations](fig_fitness.png)", "",
             "![network size over generations](fig_size.png)", ""]
    for task in a.tasks:
        runs = [s for s in summaries if s["task"] == task]
        if not runs:
            continue
        lines += [f"## {task}", "",
                  "Medians over seeds with [first, third quartile]. Fitness columns from "
                  "history.csv (one episode per evaluation, the generation's episode seed); "
                  f"the claim metrics re-run the final best (best.json) from {a.starts} fresh "
                  "starts.", ""]
        obstacle = runs[0]["claims"].get("collisions") is not None
        head = ["algorithm", "runs", "evaluations", "budget", "best within budget",
                "last best within budget", "hidden", "synapses", "bistable hidden",
                "fresh-start fitness"]
        head += (["collisions / starts", "coverage"] if obstacle
                 else ["reach fraction", "mean distance 2nd half (m)"])
        head += ["transfer ratio", "wall time per run (s)"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for algo in a.algorithms:
            mine = [s for s in runs if s["algorithm"] == algo]
            if not mine:
                continue
            c = [s["claims"] for s in mine]
            row = [algo, str(len(mine)), _fmt([s["evaluations"] for s in mine], 0),
                   str(mine[0]["budget"]), _fmt([s["best_within_budget"] for s in mine]),
                   _fmt([s["last_best_within_budget"] for s in mine]),
                   _fmt([x["hidden"] for x in c], 0), _fmt([x["synapses"] for x in c], 0),
                   _fmt([x["bistable_hidden"] for x in c], 0),
                   _fmt([x["fresh_mean_fitness"] for x in c])]
            if obstacle:
                row += [f"{sum(x['collisions'] for x in c)} / {sum(x['starts'] for x in c)}",
                        _fmt([x["coverage"] for x in c], 2)]
            else:
                row += [_fmt([x["reach_fraction"] for x in c], 2),
                        _fmt([x["mean_dist_2nd_half_m"] for x in c], 3)]
            row += [_fmt([x["transfer_ratio"] for x in c], 2), _fmt([s["wall_s"] for s in mine])]
            lines.append("| " + " | ".join(row) + " |")
        lines += ["", "Per run:", "", "| run | evaluations | best within budget | hidden | "
                  "synapses | bistable | fresh-start fitness | wall s |", "|---|---|---|---|---|"
                  "---|---|---|"]
        for s in runs:
            c = s["claims"]
            lines.append(f"| {s['run']} | {s['evaluations']} | {s['best_within_budget']:.1f} "
                         f"| {c['hidden']} | {c['synapses']} | {c['bistable_hidden']} | "
                         f"{c['fresh_mean_fitness']:.1f} | {s['wall_s']:.0f} |")
        lines.append("")
    total = sum(s["wall_s"] for s in summaries)
    lines += [f"Evolution wall time of all {len(summaries)} runs: {total:.0f} s "
              f"({total / 3600:.2f} h); this compare command took {elapsed:.0f} s in all "
              "(runs it reused cost nothing; the claim metrics and transfer checks included).",
              ""]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if wants_help(argv):
        emit(__doc__.rstrip() + "\n\n" + key_table(KEYS))  # ends quietly in a pipe (| head)
        return 0
    from .ens3.genome import atomic_write_text

    a = parse_args(argv)
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    t0 = time.perf_counter()
    a.out.mkdir(parents=True, exist_ok=True)
    summaries = []
    for task in a.tasks:
        for seed in a.seeds:
            ens3_run = None
            algos = sorted(a.algorithms, key=lambda x: ALGORITHM_ORDER.index(x))
            if "ens3" not in algos:
                raise UserError("algorithms= must include ens3: NEAT and CMA-ES take its "
                                "episode seeds")
            for algo in algos:
                run = ensure_run(a, task, algo, seed, ens3_run if algo != "ens3" else None)
                if algo == "ens3":
                    ens3_run = run
                summaries.append(run_summary(run, task, algo, seed, a))
    figures(summaries, a)
    atomic_write_text(a.out / "comparison.json", json.dumps(summaries, indent=1) + "\n")
    atomic_write_text(a.out / "COMPARISON.md", report(summaries, a, started,
                                                      time.perf_counter() - t0))
    print(f"wrote {a.out / 'COMPARISON.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    run_cli(main)
