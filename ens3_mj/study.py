"""`python -m ens3_mj.study [scale=reduced|paper] [seeds=3] [cells=a,b] [runs=DIR] ...`

The factor study of issue 12: a grid of configurations (cells) x seeds, each evolved with
the same code path as `python -m ens3_mj.evolve` (pool locally, `evaluator=ray
ray_address=...` for a cluster) and its last best measured for the claims (best F1, coverage
at two horizons and collisions from fresh starts, bistable elements, light ring radius, dark
turning radius intact and ablated, transfer ratio on the virtual Khepera); STUDY.md gets one
row per cell, medians over seeds with a bootstrap 90 % interval, and a figure.

The grid is data (tasks/_study.yaml, or grid=FILE): cells of config overrides on the default
world. A key the tasks do not have is refused in one line. Finished runs (checkpoint at the
last generation) and their measurements (study_metrics.json in the run folder) are reused, so
a rerun only does what is missing; a cell whose config equals an earlier cell's (a key set to
its default) is that cell's runs. `plan=true` lists what would be reused, resumed or evolved
and how long it takes at the speed of the finished runs in the folder, and stops. Nothing is
evolved into the repository's committed results/ unless write=true asks for it.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import progress
from .cli import Key, dataclass_keys, emit, flatten, key_table, parse_keys, settings_of, wants_help
from .config import TaskSpec, compose, known_tasks, to_dict
from .ens3.genome import Genome, atomic_write_text
from .errors import UserError, run_cli
from .files import loads_yaml, read_text_capped
from .paths import repo_root, tasks_dir
from .rundir import RunDir, run_name
from .stats import bootstrap_median

EXPERIMENTS = ("obstacle", "light")
CELL_KEYS = {"set", "obstacle", "light", "task", "experiments"}
#: Config keys that say how a run is executed, not what it is: they may differ on reuse.
EXECUTION_KEYS = {"out", "workers", "evaluator", "ray_address", "log"}
#: The table's columns: (metric key, heading, digits).
COLUMNS = [("best_F1", "best F1", 0), ("F1_fresh", "F1 fresh starts", 0),
           ("coverage_short", "coverage {h0}", 2),
           ("coverage_long", "coverage {h1}", 2), ("collisions", "collisions / {n}", 1),
           ("train_pick_coverage_long", "training pick: coverage {h1}", 2),
           ("bistable_last", "bistable (obstacle best)", 1),
           ("bistable_generations", "gens with bistable", 2),
           ("ring_radius_m", "light ring radius m", 3),
           ("dark_radius_m", "dark radius m", 3), ("ablated_dark_radius_m", "ablated m", 3),
           ("transfer_obstacle", "transfer obstacle", 2),
           ("transfer_light", "transfer light", 2)]


@dataclasses.dataclass
class Settings:
    grid: Path = dataclasses.field(default_factory=lambda: tasks_dir() / "_study.yaml")
    scale: str | None = None
    seeds: int | None = None
    cells: list[str] | None = None
    runs: Path = Path("runs/study")
    report: Path = Path("STUDY.md")
    docs: Path = Path("docs/study")
    workers: int = 0
    evaluator: str = "pool"
    ray_address: str | None = None
    plan: bool = False
    write: bool = False


@dataclasses.dataclass
class Plan:
    """One run of the grid: a cell's experiment with one seed."""

    cell: str
    experiment: str
    task: str
    seed: int
    overrides: list[str]  # key=value, Hydra syntax, as `python -m ens3_mj.evolve` takes
    out: Path
    generations: int


# -- the grid ----------------------------------------------------------------------------------

def load_grid(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise UserError(f"grid file {path} not found; give grid=FILE (see tasks/_study.yaml)")
    grid = loads_yaml(read_text_capped(path, "grid"), str(path))
    if not isinstance(grid, dict) or not isinstance(grid.get("cells"), dict) or not grid["cells"]:
        raise UserError(f"{path} needs a 'cells' mapping of name: overrides (see "
                        "tasks/_study.yaml)")
    if not isinstance(grid.get("scales"), dict) or not grid["scales"]:
        raise UserError(f"{path} needs a 'scales' mapping (e.g. reduced: {{obstacle: ...}})")
    for name, cell in grid["cells"].items():
        cell = cell or {}
        if not isinstance(cell, dict) or set(cell) - CELL_KEYS:
            bad = sorted(set(cell) - CELL_KEYS) if isinstance(cell, dict) else cell
            raise UserError(f"cell {name!r}: {bad} is not a cell key; use "
                            f"{', '.join(sorted(CELL_KEYS))}")
    return grid


def _value(v: Any) -> str:
    """A YAML value as a Hydra override value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if v is None:
        return "null"
    if isinstance(v, int | float | str):
        return str(v)
    if isinstance(v, list) and all(isinstance(x, int | float | str) for x in v):
        return "[" + ",".join(_value(x) for x in v) + "]"
    raise UserError(f"override value {v!r} is not a number, string, boolean or list of them")


def _has_key(cfg: dict[str, Any], dotted: str) -> bool:
    node: Any = cfg
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def scale_of(grid: dict[str, Any], s: Settings) -> tuple[str, dict[str, Any]]:
    name = s.scale or str(grid.get("scale", "reduced"))
    if name not in grid["scales"]:
        raise UserError(f"scale={name!r} unknown; the grid has {', '.join(grid['scales'])}")
    return name, grid["scales"][name] or {}


def measure_settings(grid: dict[str, Any], scale: dict[str, Any]) -> dict[str, Any]:
    m = {"horizons": [5000, 20000], "starts": 10, "light_starts": 10, "dark_starts": 3,
         "dark_steps": 2000, "transfer_starts": 10, "transfer_duration": 10.0}
    m.update(grid.get("measure") or {})
    m.update(scale.get("measure") or {})
    if len(m["horizons"]) != 2:
        raise UserError(f"measure.horizons must list two step counts, got {m['horizons']}")
    return m


def plans(grid: dict[str, Any], s: Settings) -> list[Plan]:
    """Every run of the selected cells x seeds, its overrides checked against the task."""
    names = s.cells or list(grid["cells"])
    missing = [c for c in names if c not in grid["cells"]]
    if missing:
        raise UserError(f"cell {missing[0]!r} is not in {s.grid}; cells: "
                        f"{', '.join(grid['cells'])}")
    _, scale = scale_of(grid, s)
    seeds = s.seeds if s.seeds is not None else int(grid.get("seeds", 3))
    out = []
    defaults: dict[str, dict[str, Any]] = {}
    for name in names:
        cell = grid["cells"][name] or {}
        exps = cell.get("experiments") or grid.get("experiments") or list(EXPERIMENTS)
        for exp in exps:
            if exp not in EXPERIMENTS:
                raise UserError(f"cell {name!r}: experiment {exp!r} unknown; use "
                                f"{', '.join(EXPERIMENTS)}")
            task = (cell.get("task") or {}).get(exp, exp)
            if task not in known_tasks():
                raise UserError(f"cell {name!r}: task {task!r} unknown; known tasks: "
                                f"{', '.join(known_tasks())}")
            sets = {**(cell.get("set") or {}), **(cell.get(exp) or {})}
            if task not in defaults:
                defaults[task] = to_dict(compose(task))
            for key in sets:
                if not _has_key(defaults[task], key):
                    raise UserError(f"cell {name!r}: unknown config key {key!r} for task "
                                    f"{task} (not in tasks/{task}.yaml or _defaults.yaml); "
                                    "fix the grid or use a version that has the key")
            evo = dict(scale.get(exp) or {})
            over = [f"{k}={_value(v)}" for k, v in {**evo, **sets}.items()]
            gens = int({**evo, **sets}.get("generations", defaults[task]["generations"]))
            for seed in range(seeds):
                out.append(Plan(name, exp, task, seed, [f"seed={seed}", *over],
                                s.runs / name / run_name(exp, seed), gens))
    return out


# -- running -----------------------------------------------------------------------------------

#: the repository's committed results (absent in an installed wheel)
_ROOT = repo_root()
COMMITTED = _ROOT / "results" if _ROOT else None


def share_equal(todo: list[Plan], grid: dict[str, Any], s: Settings) -> dict[str, str]:
    """Point every plan whose config equals an earlier cell's (in the grid's order, selected
    or not: e.g. a cell that sets a key to its default) at that cell's run folder, so that
    equal configs are evolved once. Returns {cell: the cell it shares with}."""
    every = plans(grid, dataclasses.replace(s, cells=None))
    first: dict[str, Plan] = {}
    for p in every:
        first.setdefault(json.dumps(_strip(_config_of(p)), sort_keys=True, default=str), p)
    shared: dict[str, str] = {}
    for p in todo:
        owner = first[json.dumps(_strip(_config_of(p)), sort_keys=True, default=str)]
        if owner.cell != p.cell:
            p.out = owner.out
            shared[p.cell] = owner.cell
    return shared


#: keys added after runs were made, and what a run made before them did (its config lacks
#: the key): equal to a plan that sets that value
BEFORE_KEYS = {"episodes": 1, "episodes_aggregate": "mean", "fitness.variant": "f1",
               "fitness.beta": 1.0, "fitness.window": 10, "validation.episodes": 0,
               "validation.top": 1}


def config_diff(plan: Plan) -> str | None:
    """How the config in the plan's folder differs from the plan's (the first key, with both
    values), or None: equal, or no folder yet. A key the run predates counts as its
    `BEFORE_KEYS` value."""
    rd = RunDir(plan.out)
    if not rd.config_file.is_file():
        return None
    have = dict(flatten(_strip(to_dict(rd.saved_config()))))
    want = dict(flatten(_strip(_config_of(plan))))
    for k in sorted(set(have) | set(want)):
        a = have.get(k, BEFORE_KEYS.get(k, "absent"))
        b = want.get(k, BEFORE_KEYS.get(k, "absent"))
        if a != b:
            return f"{k}: {a} in the folder, {b} here"
    return None


def status(plan: Plan) -> tuple[str, str, int]:
    """What `ensure` does with `plan` (refused, reuse, resume or evolve), said in words, and
    the generations left to evolve."""
    rd = RunDir(plan.out)
    diff = config_diff(plan)
    if diff:
        return "refused", f"evolved with another config ({diff})", 0
    if finished(plan.out, plan.generations):
        return "reuse", "reuse", 0
    if rd.checkpoint.is_file():
        done = int(rd.checkpoint_data()["generation"])
        return "resume", f"resume at generation {done}", plan.generations - done
    return "evolve", "evolve", plan.generations


def _work(cfg: dict[str, Any]) -> tuple:
    """What sets a generation's work: (experiment, population, steps, episodes)."""
    return (cfg["experiment"], int(cfg["population"]), int(cfg["steps"]),
            int(cfg.get("episodes", 1)))


def seconds_per_generation(runs: Path) -> dict[tuple, float]:
    """Median wall seconds per generation of the finished runs under `runs`, by what sets a
    generation's work: (experiment, population, steps, episodes)."""
    by: dict[tuple, list[float]] = {}
    for timing in runs.glob("*/*/timing.csv"):
        try:
            key = _work(RunDir(timing.parent).load_config())
            rows = timing.read_text().splitlines()[1:]
            by.setdefault(key, []).extend(float(r.split(",")[1]) for r in rows if r)
        except (UserError, KeyError, ValueError, IndexError, OSError):
            continue
    return {k: float(statistics.median(v)) for k, v in by.items() if v}


def print_plan(todo: list[Plan], shared: dict[str, str], s: Settings) -> None:
    """The dry run's table (stdout): every run, what happens to it, and the time it takes."""
    speed = seconds_per_generation(s.runs)
    total, unknown = 0.0, 0
    emit(f"study plan: {len(todo)} runs in {s.runs} (nothing is evolved: plan=true)")
    for p in todo:
        kind, what, left = status(p)
        what = f"refused, {what}" if kind == "refused" else what
        key = _work(_config_of(p))
        est = ""
        if left:
            if key in speed:
                total += left * speed[key]
                est = f"  ~{left * speed[key] / 60:.0f} min ({left} gen x {speed[key]:.1f} s)"
            else:
                unknown += 1
                est = f"  {left} gen, no finished run here to time it by"
        note = f" (= cell {shared[p.cell]})" if p.cell in shared else ""
        emit(f"  {p.cell}{note} {p.experiment} seed {p.seed}: {what}  {p.out}{est}")
    emit(f"to evolve: ~{total / 60:.0f} min at the measured speed"
         + (f", plus {unknown} runs not timed" if unknown else "")
         + "; measuring the winners comes on top")


def refuse_committed(todo: list[Plan], s: Settings) -> None:
    """Evolving into the repository's committed results/ only when asked (write=true)."""
    if COMMITTED is None:
        return
    try:
        inside = s.runs.resolve().is_relative_to(COMMITTED)
    except OSError:
        return
    if not inside or s.write:
        return
    new = [p for p in todo if status(p)[2]]
    if new:
        raise UserError(f"runs={s.runs} holds committed results and {len(new)} runs would be "
                        f"evolved into it (first: cell {new[0].cell}); choose runs=runs/study, "
                        "or add write=true to add to the committed results")

_composed: dict[tuple, dict[str, Any]] = {}


def _config_of(plan: Plan) -> dict[str, Any]:
    """The plan's composed config; composed once per task and overrides other than the seed
    (the grid's seeds differ in that literal only)."""
    rest = tuple(o for o in plan.overrides if not o.startswith("seed="))
    key = (plan.task, rest)
    if key not in _composed:
        _composed[key] = to_dict(compose(plan.task, list(rest)))
    cfg = copy.deepcopy(_composed[key])
    cfg["seed"] = plan.seed
    return cfg


def _strip(cfg: dict[str, Any]) -> dict[str, Any]:
    """The config without how it was run: execution keys and the provenance block (where, when
    and by which command a run was made says nothing about what it evolved)."""
    return {k: v for k, v in cfg.items() if k not in EXECUTION_KEYS and k != "provenance"}


def finished(run: Path, generations: int) -> bool:
    """A run folder is complete when its checkpoint stands at the last generation."""
    rd = RunDir(run)
    if not rd.checkpoint.is_file():
        return False
    try:
        return int(rd.checkpoint_data()["generation"]) >= generations
    except (UserError, KeyError, TypeError, ValueError):
        raise UserError(f"{rd.checkpoint} is corrupt; delete {run} to evolve it again") from None


def ensure(plan: Plan, s: Settings) -> Path:
    """The finished run folder of `plan`: reused, resumed, or evolved through evolve.run."""
    from .evolve import run as evolve

    run = plan.out
    kind, what, _ = status(plan)
    if kind == "refused":
        raise UserError(f"{run} was {what}; delete it or choose another runs=DIR")
    if kind == "reuse":
        return run
    execution = [f"workers={s.workers}", f"evaluator={s.evaluator}"]
    if s.ray_address:
        execution.append(f"ray_address={s.ray_address}")
    if kind == "resume":
        evolve(resume=run, overrides=execution)
    else:
        evolve(plan.task, [*plan.overrides, f"out={run}", "log=none", *execution])
    return run


# -- measuring ---------------------------------------------------------------------------------

#: 2 (issue 23): the transfer column's simulation side runs the run's own world (1: the
#: task's default world), the validated winner is measured, with its fresh-start F1
MEASURE_VERSION = 3  # 3: fresh-start F1 is the paper's F1 in every fitness variant


def winner(run: Path) -> tuple[int, Genome, Path]:
    """The controller a run is measured by: its validated winner (best.json, when the run
    validated: the best by a score selection never saw), else, for runs made without
    validation, the last generation's best (best.json there is the luckiest episode). Returns
    its generation, genome and file."""
    rd = RunDir(run)
    if rd.best_file.is_file():
        best = rd.best()
        if best.meta.get("selected_by") == "validation":
            return int(best.meta["generation"]), best, rd.best_file
    g = rd.generations()[-1]
    return g, rd.genome(g), rd.genome_file(g)


def _last_best(run: Path) -> tuple[int, Genome, TaskSpec, dict[str, Any], Path]:
    rd = RunDir(run)
    cfg = rd.load_config()
    g, genome, file = winner(run)
    return g, genome, TaskSpec.from_config(cfg), cfg, file


def paper_f1(spec: TaskSpec) -> TaskSpec:
    """The run's world scored with the paper's F1: fresh-start F1 compares runs evolved under
    any fitness variant (fm, straight) with each other and with the references."""
    if spec.experiment != "obstacle":
        return spec
    return dataclasses.replace(spec, fitness={**spec.fitness, "variant": "f1"})


def _median(xs: list[float]) -> float:
    xs = [float(x) for x in xs if x == x]
    return float(statistics.median(xs)) if xs else math.nan


def bistable_summary(hist: dict[str, Any]) -> dict[str, Any]:
    """Claim 6's numbers from `analysis.element_history`: bistable elements in the last best,
    the share of generations whose best holds one, the longest persistence, the population's
    share (the study's and compare's column keys)."""
    return {"bistable_last": hist["per_generation"][-1],
            "bistable_generations": hist["generations_with"] / max(len(hist["generations"]), 1),
            "bistable_persistence": hist["longest_persistence"],
            "bistable_population": hist["population_share"]}


def measure_obstacle(run: Path, m: dict[str, Any]) -> dict[str, Any]:
    from .analysis import drive_through, element_history, exploration, transfer_starts
    from .evaluation import Rollout

    g, genome, spec, cfg, file = _last_best(run)
    h0, h1 = (int(x) for x in m["horizons"])
    ex = exploration(genome, paper_f1(spec), int(m["starts"]), (h0, h1))
    hist = element_history(run)
    trace = Rollout(spec).run(genome, 1000, trace=True).trace
    # the simulation side in the run's own world (its overrides), the robot the measured twin
    tr = transfer_starts(file, spec, range(int(m["transfer_starts"])),
                         float(m["transfer_duration"]))
    pick = {}
    if RunDir(run).best_train_file.is_file():  # validated: the training pick, measured alike
        tx = exploration(RunDir(run).best_train(), paper_f1(spec), int(m["starts"]), (h0, h1))
        pick = {"train_pick_F1_fresh": _median([e.f1 for e in tx]),
                "train_pick_coverage_long": _median([e.coverage[1] for e in tx]),
                "train_pick_collisions": int(sum(e.collided for e in tx))}
    return {"generation_obstacle": g, "winner": file.name,
            "F1_fresh": _median([e.f1 for e in ex]), **pick,
            "best_F1": float(RunDir(run).columns()["best_task_fitness"][-1]),
            "coverage_short": _median([e.coverage[0] for e in ex]),
            "coverage_long": _median([e.coverage[1] for e in ex]),
            "collisions": int(sum(e.collided for e in ex)), "starts": len(ex),
            "clearance_m": _median([e.clearance for e in ex]),
            "backwards_obstacle": _median([e.backwards for e in ex]),
            **bistable_summary(hist),
            "bistable_driven": sum(d.driven for d in drive_through(genome, spec, trace)),
            "transfer_obstacle": tr.median, "transfer_obstacle_p10_p90": list(tr.spread),
            "twin_obstacle": tr.twin}


def measure_light(run: Path, m: dict[str, Any]) -> dict[str, Any]:
    from .analysis import (
        ablate,
        backwards_share,
        element_history,
        lamp_approach,
        transfer_starts,
        turning_radius,
        without_lamps,
    )
    from .evaluation import Rollout

    g, genome, spec, cfg, file = _last_best(run)
    app = lamp_approach(genome, spec, int(m["light_starts"]), seed=2000)
    dark = without_lamps(dataclasses.replace(spec, steps=int(m["dark_steps"])))
    seeds = [5000 + k for k in range(int(m["dark_starts"]))]
    radius = [_median([turning_radius(r.trace["pose"]) for r in
                       Rollout(dark).run_starts(x, seeds, trace=True)])
              for x in (genome, ablate(genome, "proximity"))]
    back = [backwards_share(r.trace["motors"])
            for r in Rollout(spec).run_starts(genome, [2000, 2001], trace=True)]
    tr = transfer_starts(file, spec, range(int(m["transfer_starts"])),
                         float(m["transfer_duration"]))
    return {"generation_light": g, "winner_light": file.name,
            "best_F2": float(RunDir(run).columns()["best_task_fitness"][-1]),
            "ring_radius_m": _median([a.mean_distance_second_half for a in app]),
            "reach_fraction": sum(a.reached for a in app) / len(app),
            "backwards_light": _median(back),
            "dark_radius_m": radius[0], "ablated_dark_radius_m": radius[1],
            "bistable_last_light": element_history(run)["per_generation"][-1],
            "transfer_light": tr.median, "transfer_light_p10_p90": list(tr.spread),
            "twin_light": tr.twin}


def cached_metrics(run: Path, experiment: str, m: dict[str, Any],
                   file: str = "study_metrics.json") -> dict[str, Any] | None:
    """The run's claim metrics from `file` in the run folder when they were measured with the
    settings `m` on the run's last generation; None when they must be measured (again)."""
    f = run / file
    last = winner(run)[0]
    if f.is_file():
        try:
            old = json.loads(f.read_text())
            if (old.get("measure") == m and old.get("version", 1) == MEASURE_VERSION
                    and old["metrics"][f"generation_{experiment}"] == last):
                return old["metrics"]
        except (json.JSONDecodeError, KeyError, TypeError):
            pass  # measured again
    return None


def measured(run: Path, experiment: str, m: dict[str, Any],
             file: str = "study_metrics.json") -> dict[str, Any]:
    """The run's claim metrics, from `file` (study_metrics.json) when it was measured the same
    way on the same last generation (compare keeps its own file beside the run)."""
    old = cached_metrics(run, experiment, m, file)
    if old is not None:
        return old
    t0 = time.perf_counter()
    metrics = (measure_obstacle if experiment == "obstacle" else measure_light)(run, m)
    metrics[f"measure_s_{experiment}"] = round(time.perf_counter() - t0, 1)
    atomic_write_text(run / file, json.dumps({"measure": m, "version": MEASURE_VERSION,
                                              "metrics": metrics}, indent=1))
    return metrics


def references(cell: str, plan: Plan, m: dict[str, Any], s: Settings) -> dict[str, Any]:
    """The hand-built references measured in the cell's obstacle world (cached)."""
    from .analysis import REFERENCE_NAMES, exploration, reference

    f = s.runs / cell / "references.json"
    if f.is_file():
        try:
            old = json.loads(f.read_text())
            if old.get("measure") == m:
                return old["references"]
        except (json.JSONDecodeError, KeyError, AttributeError):
            pass  # measured again below
    spec = TaskSpec.from_config(_config_of(plan))
    out = {}
    for name in REFERENCE_NAMES:
        ref = reference(name).with_inputs(spec.input_labels)  # e.g. the constant input, unwired
        ex = exploration(ref, paper_f1(spec), int(m["starts"]), tuple(m["horizons"]))
        out[name] = {"F1": _median([e.f1 for e in ex]),
                     "coverage_short": _median([e.coverage[0] for e in ex]),
                     "coverage_long": _median([e.coverage[1] for e in ex]),
                     "collisions": int(sum(e.collided for e in ex)),
                     "clearance_m": _median([e.clearance for e in ex])}
    f.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(f, json.dumps({"measure": m, "references": out}, indent=1))
    return out


# -- summarising -------------------------------------------------------------------------------

def _fmt(v: Any, nd: int) -> str:
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.{nd}f}"
    return str(v)


def summarise(rows: dict[str, dict[int, dict[str, Any]]]) -> dict[str, dict[str, tuple]]:
    """Per cell and metric: (median, low, high) over seeds."""
    out: dict[str, dict[str, tuple]] = {}
    for cell, by_seed in rows.items():
        out[cell] = {}
        for key, _, _ in COLUMNS:
            vals = [r[key] for r in by_seed.values() if key in r]
            if vals:
                out[cell][key] = bootstrap_median(vals)
    return out


def write_report(s: Settings, scale_name: str, scale: dict[str, Any], m: dict[str, Any],
                 done: list[tuple[Plan, Path]], rows: dict[str, dict[int, dict[str, Any]]],
                 refs: dict[str, dict[str, Any]], figure: str | None) -> None:
    from .analysis import REFERENCE_NAMES, ideal_sweep, nearest_reference, sweep_step

    h0, h1 = m["horizons"]
    summary = summarise(rows)
    heads = [h.format(h0=h0, h1=h1, n=m["starts"]) for _, h, _ in COLUMNS]
    lines = ["# Factor study", "",
             f"Generated by `python -m ens3_mj.study` on {time.strftime('%Y-%m-%d')} from the "
             f"run folders under `{s.runs}` (grid {s.grid.name}).", "",
             f"**Scale: {scale_name}**: " + "; ".join(
                 f"{e} {v.get('generations')} generations x population {v.get('population')} x "
                 f"{v.get('steps')} steps" for e, v in scale.items() if e in EXPERIMENTS) + ".",
             f"Measured on each run's winner (best.json where the run validated it on fixed "
             "episodes, else the last generation's best; the training pick, best_train.json, "
             "measured alike where it exists): F1 from the fresh starts, coverage of the free "
             f"5 cm cells at {h0} and {h1} steps and collisions from {m['starts']} fresh "
             f"starts (one episode of {h1} "
             "steps that runs on after a contact); bistable = positive loops with gain > 1 "
             "(analysis.bistable_elements) in the best of the last generation and the share of "
             f"generations whose best holds one; light ring radius = median over "
             f"{m['light_starts']} starts of the mean lamp distance in the second half; dark "
             f"radius = median turning radius over {m['dark_starts']} starts of "
             f"{m['dark_steps']} steps without a lamp, intact and without the proximity "
             f"synapses; transfer = median robot/sim fitness over {m['transfer_starts']} "
             f"virtual-Khepera checks of {m['transfer_duration']} s. Each cell: median over "
             "seeds [bootstrap 90 % interval].", "",
             "| cell | seeds | " + " | ".join(heads) + " |",
             "|---|---|" + "---|" * len(heads)]
    for cell, stats in summary.items():
        n = len(rows[cell])
        vals = []
        for key, _, nd in COLUMNS:
            if key in stats:
                med, lo, hi = stats[key]
                vals.append(f"{_fmt(med, nd)} [{_fmt(lo, nd)}, {_fmt(hi, nd)}]")
            else:
                vals.append("-")
        lines.append(f"| {cell} | {n} | " + " | ".join(vals) + " |")
    lines += ["", "Reference controllers (ens3_mj/references, hand-built, zero biases) in each "
              "cell's obstacle world, and which one each evolved best resembles (nearest in "
              "coverage at the long horizon and mean wall distance / 10 cm):", "",
              f"| cell | controller | F1 | coverage {h0} | coverage {h1} | collisions | "
              "wall distance m | resembles |", "|---|---|---|---|---|---|---|---|"]
    for cell, ref in refs.items():
        feats = {k: (v["coverage_long"], v["clearance_m"]) for k, v in ref.items()}
        for name in REFERENCE_NAMES:
            r = ref[name]
            lines.append(f"| {cell} | {name} | {r['F1']:.0f} | {r['coverage_short']:.2f} | "
                         f"{r['coverage_long']:.2f} | {r['collisions']} | "
                         f"{r['clearance_m']:.3f} | |")
        for seed, r in sorted(rows[cell].items()):
            if "coverage_long" in r:
                near = nearest_reference(r["coverage_long"], r["clearance_m"], feats)
                lines.append(f"| {cell} | obstacle best, seed {seed} | {r['best_F1']:.0f} | "
                             f"{r['coverage_short']:.2f} | {r['coverage_long']:.2f} | "
                             f"{r['collisions']} | {r['clearance_m']:.3f} | {near} |")
    if refs:
        cell0 = next(iter(refs))
        plan0 = next(p for p, _ in done if p.cell == cell0 and p.experiment == "obstacle")
        spec = TaskSpec.from_config(_config_of(plan0))
        steps, cov = ideal_sweep(spec.arena, sweep_step(spec))
        at = [float(np.interp(h, steps, cov)) for h in (h0, h1)]
        lines += ["", f"Ceiling (ideal sweep with the true map, {cell0}'s arena): "
                  f"{at[0]:.2f} at {h0} steps, {at[1]:.2f} at {h1} steps; 70 % after "
                  f"{steps[np.searchsorted(cov, 0.7)]:.0f} steps."]
    lines += ["", "Per run (the numbers above come from these folders: history.csv and "
              "study_metrics.json):", "",
              "| run | generations | evolution wall time min | key metrics |",
              "|---|---|---|---|"]
    for plan, run in done:
        r = rows[plan.cell][plan.seed]
        wall = RunDir(run).wall_seconds()
        keys = [k for k, _, _ in COLUMNS if k in r and (
            (plan.experiment == "obstacle") == (k not in ("ring_radius_m", "dark_radius_m",
                                                          "ablated_dark_radius_m",
                                                          "transfer_light")))]
        txt = ", ".join(f"{k} {_fmt(r[k], 3)}" for k in keys)
        lines.append(f"| {run.as_posix()} | {plan.generations} | {wall / 60:.2f} | {txt} |")
    if figure:
        lines += ["", f"![study]({figure})"]
    notes = s.docs / "discussion.md"  # hand-written reading of the numbers, kept across reruns
    if notes.is_file():
        lines += ["", notes.read_text().rstrip()]
    atomic_write_text(s.report, "\n".join(lines) + "\n")
    atomic_write_text(s.report.with_suffix(".json"), json.dumps(
        {"scale": scale_name, "measure": m, "summary": summary, "rows": rows,
         "references": refs}, indent=1, default=str))


# -- command line ------------------------------------------------------------------------------

KEYS = dataclass_keys(
    Settings,
    Key("grid", Path, help="the grid: cells of config overrides and scales",
        shown="tasks/_study.yaml"),
    Key("scale", help="a scale of the grid (e.g. reduced, paper)", shown="the grid's scale"),
    Key("seeds", int, help="seeds per cell", lo=1, shown="the grid's seeds", example="3"),
    Key("cells", str, help="cells to run, comma-separated", many=True, shown="every cell",
        example="default,cluttered"),
    Key("runs", Path, help="folder of the run folders (runs/CELL/EXPERIMENT-seedS)"),
    Key("report", Path, help="the report (and its .json beside it)"),
    Key("docs", Path, help="folder of the figure"),
    Key("workers", int, help="evaluation processes per run (0 = one per core)", lo=0),
    Key("evaluator", help="how each run evaluates", choices=("pool", "ray")),
    Key("ray_address", help="evaluator=ray: the cluster's host:port"),
    Key("plan", bool, help="a dry run: list what would be reused, resumed or evolved and how "
        "long it takes at the speed of the finished runs here, then stop"),
    Key("write", bool, help="allow evolving into a folder under the repository's results/ "
        "(committed runs are never added to unasked)"),
)


def parse(argv: list[str]) -> Settings:
    return settings_of(Settings, parse_keys(argv, KEYS))


def main(argv: list[str]) -> int:
    if wants_help(argv):
        emit(__doc__.rstrip() + "\n\n" + key_table(KEYS))  # ends quietly in a pipe (| head)
        return 0
    s = parse(argv)
    grid = load_grid(s.grid)
    scale_name, scale = scale_of(grid, s)
    m = measure_settings(grid, scale)
    todo = plans(grid, s)  # every key checked before anything runs
    shared = share_equal(todo, grid, s)
    if s.plan:
        print_plan(todo, shared, s)
        return 0
    refuse_committed(todo, s)
    for cell, owner in sorted(shared.items()):
        print(f"cell {cell} has the config of cell {owner}: its runs are {owner}'s",
              file=sys.stderr)
    done: list[tuple[Plan, Path]] = []
    for plan in todo:
        done.append((plan, ensure(plan, s)))
    rows: dict[str, dict[int, dict[str, Any]]] = {}
    refs: dict[str, dict[str, Any]] = {}
    for plan, run in progress.track(done, "measuring", "runs"):
        t0 = time.perf_counter()
        metrics = measured(run, plan.experiment, m)
        rows.setdefault(plan.cell, {}).setdefault(plan.seed, {}).update(metrics)
        if plan.experiment == "obstacle" and plan.cell not in refs:
            refs[plan.cell] = references(plan.cell, plan, m, s)
        progress.echo(f"{run}: measured ({time.perf_counter() - t0:.0f} s)", err=True)
    from .figures import fig_study

    s.docs.mkdir(parents=True, exist_ok=True)
    fig = s.docs / "study.png"
    fig_study(rows, [(k, h.format(h0=m["horizons"][0], h1=m["horizons"][1], n=m["starts"]))
                     for k, h, _ in COLUMNS], fig)
    write_report(s, scale_name, scale, m, done, rows, refs,
                 Path(os.path.relpath(fig, s.report.parent)).as_posix())
    print(f"wrote {s.report}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    run_cli(main)
