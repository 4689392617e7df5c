"""`python -m ens3_mj.evolve task=light [key=value ...]`: run an ENS3 experiment.

    python -m ens3_mj.evolve task=obstacle seed=3 generations=100 workers=2 out=runs/obs3
    python -m ens3_mj.evolve resume=runs/obs3            # continue a stopped run
    python -m ens3_mj.evolve task=light --help           # every key and its default

The run directory holds config.yaml (the resolved config), history.csv (deterministic: the
same seed and config give the same file, whatever the worker count), timing.csv (wall-clock),
genomes/gen_NNNN.json (the best of every generation), best.json (the best overall),
checkpoint.json (after every generation, written atomically; JSON, never pickle) and
recording.rrd (Rerun; open it with `rerun RUN_DIR/recording.rrd`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from .config import TaskSpec, compose, to_dict
from .ens3.algorithm import ENS3, ENS3Config, GenerationResult
from .ens3.genome import Genome, atomic_write_text
from .errors import UserError, run_cli

OUTPUTS = ["motor_left", "motor_right"]
CHECKPOINT_FORMAT = "ens3-mj-checkpoint"
CHECKPOINT_VERSION = 1
HISTORY_COLUMNS = ["generation", "episode_seed", "best_fitness", "mean_fitness",
                   "median_fitness", "best_task_fitness", "population", "best_hidden",
                   "best_synapses", "mean_hidden", "mean_synapses", "evaluations"]
RESUME_KEYS = {"generations", "workers", "evaluator", "ray_address", "log"}


# -- configuration -------------------------------------------------------------------------

def parse_args(argv: list[str]) -> tuple[str | None, str | None, list[str], bool]:
    task, resume, rest, help_ = None, None, [], False
    for a in argv:
        if a in ("-h", "--help", "help"):
            help_ = True
        elif a.startswith("task="):
            task = a.split("=", 1)[1]
        elif a.startswith("resume="):
            resume = a.split("=", 1)[1]
        elif a == "log=none":
            rest += ["log.rrd=false", "log.spawn=false", "log.connect=null"]
        elif a.startswith("-"):
            raise UserError(f"unknown option {a!r}; overrides are key=value (see --help)")
        else:
            rest.append(a)
    return task, resume, rest, help_


def ens3_config(cfg: dict[str, Any]) -> ENS3Config:
    schedule: dict[int, dict[str, Any]] = {}
    for entry in cfg.get("schedule") or []:
        entry = dict(entry)
        if "generation" not in entry:
            raise UserError(f"schedule entry {entry} needs a 'generation' key")
        schedule[int(entry.pop("generation"))] = entry
    return ENS3Config.from_mapping({
        "population": cfg["population"],
        "pressure": cfg["selection"]["pressure"],
        "variation": cfg["variation"],
        "schedule": schedule,
        "neuron_cost": cfg["costs"]["neuron"],
        "synapse_cost": cfg["costs"]["synapse"],
    })


def check_config(cfg: dict[str, Any]) -> None:
    for key in ("seed", "generations", "workers"):
        v = cfg[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise UserError(f"{key}={v!r} must be a whole number >= 0")
    if cfg["generations"] < 1:
        raise UserError("generations must be at least 1")
    if cfg["evaluator"] not in ("pool", "ray"):
        raise UserError(f"evaluator={cfg['evaluator']!r} unknown; use pool or ray")
    from .recording import check_log_config

    check_log_config(cfg)


def print_help(task: str) -> None:
    cfg = to_dict(compose(task))
    print(__doc__)
    print(f"Defaults for task={task} (tasks/{task}.yaml):\n")
    print(OmegaConf.to_yaml(OmegaConf.create(cfg)))


# -- run directory ---------------------------------------------------------------------------

class RunDir:
    """Files of one run; every file a reader may load is written atomically."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.genomes = path / "genomes"

    @property
    def checkpoint(self) -> Path:
        return self.path / "checkpoint.json"

    def genome_file(self, generation: int) -> Path:
        """Where the best genome of `generation` is kept."""
        return self.genomes / f"gen_{generation:04d}.json"

    def generations(self) -> list[int]:
        """The generations whose best genome is on disk, in order."""
        return sorted(int(p.stem[4:]) for p in self.genomes.glob("gen_*.json")
                      if p.stem[4:].isdigit())

    def create(self, cfg: dict[str, Any]) -> None:
        self.genomes.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path / "config.yaml", OmegaConf.to_yaml(OmegaConf.create(cfg)))

    def load_config(self) -> dict[str, Any]:
        f = self.path / "config.yaml"
        if not f.is_file():
            raise UserError(f"{self.path} holds no run (config.yaml missing); check the path")
        try:
            return to_dict(OmegaConf.load(f))
        except Exception as exc:  # noqa: BLE001 - any parse failure is the user's file
            raise UserError(f"{f} is not a valid config ({' '.join(str(exc).split())})") from None

    def load_checkpoint(self) -> dict[str, Any]:
        f = self.checkpoint
        if not f.is_file():
            raise UserError(f"{self.path} has no checkpoint.json; start the run again without "
                            "resume=")
        try:
            ck = json.loads(f.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise UserError(f"checkpoint {f} is corrupt ({exc}); restore it or start a new "
                            "run") from None
        if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
            raise UserError(f"{f} is not an ens3-mj checkpoint")
        if ck.get("version") != CHECKPOINT_VERSION:
            raise UserError(f"{f} has checkpoint version {ck.get('version')}; this ens3-mj "
                            f"reads version {CHECKPOINT_VERSION}")
        for key in ("state", "history", "best", "generation"):
            if key not in ck:
                raise UserError(f"checkpoint {f} lacks {key!r}; it is corrupt")
        return ck

    def write_generation(self, history: list[dict], timing: list[dict], result: GenerationResult,
                         best: dict, state: dict) -> None:
        """Everything of one finished generation; the checkpoint goes last."""
        result.best_genome.save(self.genome_file(result.generation))
        Genome.from_dict(best["genome"]).save(self.path / "best.json")
        atomic_write_text(self.path / "history.csv", _csv(HISTORY_COLUMNS, history))
        atomic_write_text(self.path / "timing.csv",
                          _csv(["generation", "wall_s", "evals_per_s"], timing))
        ck = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
              "generation": result.generation + 1, "state": state, "history": history,
              "timing": timing, "best": best}
        atomic_write_text(self.checkpoint, json.dumps(ck))


def _csv(columns: list[str], rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def history_row(r: GenerationResult) -> dict[str, Any]:
    return {
        "generation": r.generation,
        "episode_seed": r.episode_seed,
        "best_fitness": repr(float(r.best_fitness)),
        "mean_fitness": repr(float(r.mean_fitness)),
        "median_fitness": repr(float(statistics.median(r.fitness))),
        "best_task_fitness": repr(float(r.best_task_fitness)),
        "population": r.population_size,
        "best_hidden": r.n_hidden[r.best_index],
        "best_synapses": r.n_synapses[r.best_index],
        "mean_hidden": repr(float(statistics.fmean(r.n_hidden))),
        "mean_synapses": repr(float(statistics.fmean(r.n_synapses))),
        "evaluations": r.population_size,
    }


# -- the run ---------------------------------------------------------------------------------

def _fmt_eta(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


def main(argv: list[str]) -> int:
    task, resume, overrides, help_ = parse_args(argv)
    if help_:
        print_help(task or "light")
        return 0
    if resume is not None:
        run = RunDir(Path(resume))
        cfg = run.load_config()
        bad = [o for o in overrides if o.split("=", 1)[0].split(".")[0] not in RESUME_KEYS]
        if bad:
            raise UserError(f"resume cannot change {bad[0]!r} (it would change the history); "
                            f"only {', '.join(sorted(RESUME_KEYS))} may be overridden")
        if task is not None and task != cfg["task"]:
            raise UserError(f"{resume} is a task={cfg['task']} run, not task={task}")
        if overrides:
            merged = OmegaConf.merge(OmegaConf.create(cfg), OmegaConf.from_dotlist(overrides))
            cfg = to_dict(merged)
        ck = run.load_checkpoint()
    else:
        cfg = to_dict(compose(task or "light", overrides))
        out = cfg.get("out") or f"runs/{cfg['task']}-seed{cfg['seed']}"
        cfg["out"] = out
        run = RunDir(Path(out))
        if run.checkpoint.exists():
            raise UserError(f"{out} already holds a run; continue it with resume={out} or "
                            "choose another out=DIR")
        ck = None
    check_config(cfg)
    spec = TaskSpec.from_config(cfg)
    algo_cfg = ens3_config(cfg)
    if ck is None:
        algo = ENS3(algo_cfg, spec.input_labels, OUTPUTS, seed=cfg["seed"])
        history: list[dict] = []
        timing: list[dict] = []
        best: dict = {"generation": -1, "fitness": -math.inf, "genome": None}
        run.create(cfg)
    else:
        algo = ENS3.from_state_dict(ck["state"])
        history, timing, best = ck["history"], ck.get("timing", []), ck["best"]
        run.create(cfg)
        print(f"resuming {run.path} at generation {algo.generation}", file=sys.stderr)
    return evolve(cfg, spec, algo, run, history, timing, best)


def evolve(cfg: dict[str, Any], spec: TaskSpec, algo: ENS3, run: RunDir, history: list[dict],
           timing: list[dict], best: dict) -> int:
    from .evaluator import make_evaluator
    from .recording import make_recorder
    from .replays import BackgroundReplays

    generations = int(cfg["generations"])
    # the recorder first: a viewer that cannot be reached must fail before workers start
    recorder = make_recorder(cfg, spec, run.path, resumed=bool(history))
    evaluator = make_evaluator(spec, int(cfg["workers"]), cfg["evaluator"], cfg.get("ray_address"))
    replays = BackgroundReplays(spec, recorder.log_replay) if recorder.replay_every else None
    t_start = time.perf_counter()
    done_here = 0
    try:
        while algo.generation < generations:
            t0 = time.perf_counter()
            seed, genomes = algo.ask()
            fitness = evaluator.evaluate(genomes, seed)
            result = algo.tell(fitness)
            wall = time.perf_counter() - t0
            row = history_row(result)
            history.append(row)
            timing.append({"generation": result.generation, "wall_s": f"{wall:.3f}",
                           "evals_per_s": f"{len(genomes) / wall:.2f}"})
            if result.best_fitness > best["fitness"]:
                best = {"generation": result.generation, "fitness": result.best_fitness,
                        "genome": result.best_genome.to_dict()}
            run.write_generation(history, timing, result, best, algo.state_dict())
            recorder.log_generation(result, wall)
            if replays is not None and recorder.replay_due(result.generation):
                replays.submit(result.generation, result.best_genome, seed)
            done_here += 1
            per_gen = (time.perf_counter() - t_start) / done_here
            print(f"gen {result.generation:4d}  best {result.best_fitness:9.1f}  "
                  f"mean {result.mean_fitness:9.1f}  pop {result.population_size:3d}  "
                  f"net {row['best_hidden']}h/{row['best_synapses']}s  "
                  f"{len(genomes) / wall:6.1f} eval/s  "
                  f"ETA {_fmt_eta(per_gen * (generations - algo.generation))}", flush=True)
    except KeyboardInterrupt:
        print(f"\ninterrupted: generation {algo.generation} is checkpointed; continue with "
              f"python -m ens3_mj.evolve resume={run.path}", file=sys.stderr)
        return 130
    finally:
        if replays is not None:
            replays.close()
        evaluator.close()
        recorder.close()
    print(f"done: best fitness {best['fitness']:.1f} (generation {best['generation']}); "
          f"run directory {run.path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    run_cli(main)
