"""`python -m ens3_mj.evolve task=light [key=value ...]`: run an ENS3 experiment.

    python -m ens3_mj.evolve task=obstacle seed=3 generations=100 workers=2 out=runs/obs3
    python -m ens3_mj.evolve resume=runs/obs3            # continue a stopped run
    python -m ens3_mj.evolve task=obstacle algorithm=neat out=runs/obs-neat   # or cmaes
    python -m ens3_mj.evolve task=light --help           # every key, its default, its comment

The run directory holds config.yaml (the resolved config), history.csv (deterministic: the
same seed and config give the same file, whatever the worker count), timing.csv (wall-clock),
genomes/gen_NNNN.json (the best of every generation), best.json (the best overall),
checkpoint.json (after every generation, written atomically; JSON, never pickle),
recording.rrd (Rerun; open it with `rerun RUN_DIR/recording.rrd`) and, at the end,
summary.png (fitness and network size per generation). config.yaml ends with a `provenance:`
block (versions, git commit, command line, date, host) that resume ignores; every genome file
carries a `meta` block (run id, task, seed, generation, fitness) that loading ignores.

Without out=, the run folder is runs/<task>-seed<seed>, or runs/<task>-seed<seed>-2, -3, ...
when that exists: a new run never reuses another run's folder; continue one with resume=DIR.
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

from . import runinfo
from .algorithms import check_algorithm, create_algorithm, restore_algorithm
from .cli import emit
from .cli import print_help as cli_help
from .config import TaskSpec, compose, to_dict, validate_config
from .ens3.algorithm import ENS3, ENS3Config, GenerationResult
from .ens3.genome import Genome, atomic_write_text
from .errors import UserError, run_cli
from .files import load_json_file, read_text_capped
from .safety import RunLock, check_fingerprint, config_fingerprint, validate_checkpoint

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
    return ENS3Config.from_mapping({
        "population": cfg["population"],
        "pressure": cfg["selection"]["pressure"],
        "selection": cfg["selection"].get("method", "rank"),
        "variation": cfg["variation"],
        "schedule": cfg.get("schedule"),  # list or mapping form, parsed and checked there
        "neuron_cost": cfg["costs"]["neuron"],
        "synapse_cost": cfg["costs"]["synapse"],
    })


def check_config(cfg: dict[str, Any]) -> None:
    """The whole config against the schema of ens3_mj.config (types, ranges, dead keys)."""
    validate_config(cfg, "config")
    TaskSpec.from_config(cfg)  # the checks that join keys (e.g. control period / timestep)
    ens3_config(cfg)
    check_algorithm(cfg)  # algorithm: ens3 | neat | cmaes and its section
    from .recording import check_log_config

    check_log_config(cfg)


def print_help(task: str) -> int:
    return cli_help(__doc__, task)


# -- run directory ---------------------------------------------------------------------------

class RunDir:
    """Files of one run; every file a reader may load is written atomically."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.genomes = path / "genomes"
        self.provenance: dict[str, Any] = {}
        self.meta: dict[str, Any] = {}  # run id, task, seed: written into every genome file
        self.fingerprint: str | None = None  # of the config, kept in every checkpoint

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
        """Write config.yaml: the resolved config, then the provenance block."""
        self.genomes.mkdir(parents=True, exist_ok=True)
        doc = {**cfg, "provenance": self.provenance} if self.provenance else cfg
        atomic_write_text(self.path / "config.yaml", OmegaConf.to_yaml(OmegaConf.create(doc)))

    def load_config(self) -> dict[str, Any]:
        f = self.path / "config.yaml"
        if not f.is_file():
            raise UserError(f"{self.path} holds no run (config.yaml missing); check the path")
        text = read_text_capped(f, "config")
        try:
            cfg = to_dict(OmegaConf.create(text))
        except RecursionError:
            raise UserError(f"{f} is nested too deeply to be a config; restore it") from None
        except Exception as exc:  # noqa: BLE001 - any parse failure is the user's file
            raise UserError(f"{f} is not a valid config ({' '.join(str(exc).split())})") from None
        # provenance says where the run came from, not what it is: never part of the config
        prov = cfg.pop("provenance", None) if isinstance(cfg, dict) else None
        self.provenance = prov if isinstance(prov, dict) else {}
        return validate_config(cfg, str(f))

    def load_checkpoint(self) -> dict[str, Any]:
        f = self.checkpoint
        if not f.is_file():
            raise UserError(f"{self.path} has no checkpoint.json; start the run again without "
                            "resume=")
        ck = load_json_file(f, "checkpoint")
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
        self._with_meta(result.best_genome, result.generation, result.best_fitness,
                        result.best_task_fitness).save(self.genome_file(result.generation))
        self._with_meta(Genome.from_dict(best["genome"]), best["generation"],
                        best["fitness"]).save(self.path / "best.json")
        atomic_write_text(self.path / "history.csv", _csv(HISTORY_COLUMNS, history))
        atomic_write_text(self.path / "timing.csv",
                          _csv(["generation", "wall_s", "evals_per_s"], timing))
        ck = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
              "generation": result.generation + 1, "state": state, "history": history,
              "timing": timing, "best": best, "config_sha256": self.fingerprint}
        # allow_nan=False: a checkpoint never holds NaN or Infinity (not JSON)
        atomic_write_text(self.checkpoint, json.dumps(ck, allow_nan=False))

    def _with_meta(self, genome: Genome, generation: int, fitness: float,
                   task_fitness: float | None = None) -> Genome:
        g = genome.copy()
        g.meta = {**self.meta, "generation": int(generation), "fitness": float(fitness)}
        if task_fitness is not None:
            g.meta["task_fitness"] = float(task_fitness)
        return g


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

def main(argv: list[str]) -> int:
    lock = RunLock(None)
    try:
        return _main(argv, lock)
    finally:
        lock.release()  # the kernel would at exit; main() may run in a longer-lived process


def _main(argv: list[str], lock: RunLock) -> int:
    task, resume, overrides, help_ = parse_args(argv)
    if help_:
        return print_help(task or "light")
    if resume is not None:
        run = RunDir(Path(resume))
        cfg = run.load_config()
        lock.acquire(run.path, create=False)
        fingerprint = config_fingerprint(cfg, RESUME_KEYS)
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
        check_fingerprint(ck, fingerprint, run.path / "config.yaml", RESUME_KEYS)
    else:
        cfg = to_dict(compose("light" if task is None else task, overrides))
        claim = not cfg.get("out")
        out = cfg.get("out") or str(runinfo.default_out(cfg["task"], cfg["seed"]))
        cfg["out"] = out
        check_config(cfg)
        if claim:  # the default folder is taken only now (input checked), atomically: no two
            run = RunDir(runinfo.claim_default_out(cfg["task"], cfg["seed"]))  # runs share one
            cfg["out"] = out = str(run.path)
        else:
            run = RunDir(Path(out))
        lock.acquire(run.path, create=True)
        fingerprint = config_fingerprint(cfg, RESUME_KEYS)
        if run.checkpoint.exists():
            raise UserError(f"{out} already holds a run; continue it with resume={out} or "
                            "choose another out=DIR")
        ck = None
    check_config(cfg)
    spec = TaskSpec.from_config(cfg)
    run.fingerprint = fingerprint
    if ck is None:
        algo = create_algorithm(cfg, spec.input_labels, OUTPUTS)  # algorithm: ens3|neat|cmaes
        history: list[dict] = []
        timing: list[dict] = []
        best: dict = {"generation": -1, "fitness": -math.inf, "genome": None}
    else:
        validate_checkpoint(ck, cfg, spec.input_labels, OUTPUTS, HISTORY_COLUMNS)
        try:
            algo = restore_algorithm(cfg, ck["state"])
        except (ValueError, OverflowError) as exc:
            raise UserError(f"checkpoint {run.checkpoint} holds a bad state ({exc}); the "
                            "checkpoint is corrupt: restore it or start a new run") from None
        history, timing, best = ck["history"], ck.get("timing", []), ck["best"]
    typed = [a for a in argv if not a.startswith(("task=", "resume="))]
    emit(runinfo.headline(cfg, run.path, typed, algo.generation if ck else None,
                          int(cfg["workers"]) or runinfo.cores()))
    if ck is None:
        run.provenance = runinfo.provenance(runinfo.new_run_id(run.path), argv)
    else:
        run.provenance.setdefault("run_id", run.path.resolve().name)
        run.provenance["resumed"] = [*run.provenance.get("resumed", []),
                                     runinfo.resumed_entry(argv)]
    run.meta = {"run_id": run.provenance["run_id"], "task": cfg["task"], "seed": cfg["seed"]}
    _writing(run, "config.yaml", run.create, cfg)
    return evolve(cfg, spec, algo, run, history, timing, best)


def _writing(run: RunDir, what: str, write: Any, *args: Any) -> None:
    """Run `write`; a full disk or a read-only folder is one line (the checkpoint on disk
    stays the last complete one: it is written last, atomically)."""
    try:
        write(*args)
    except OSError as exc:
        kept = ("; the checkpoint of the last finished generation is intact: free space and "
                f"continue with resume={run.path}") if run.checkpoint.exists() else ""
        raise UserError(f"cannot write {what} in {run.path} ({exc.strerror or exc}){kept}"
                        ) from None


def evolve(cfg: dict[str, Any], spec: TaskSpec, algo: ENS3, run: RunDir, history: list[dict],
           timing: list[dict], best: dict) -> int:
    from .evaluator import make_evaluator
    from .recording import make_recorder
    from .replays import BackgroundReplays

    generations = int(cfg["generations"])
    # the recorder first: a viewer that cannot be reached must fail before workers start
    recorder = make_recorder(cfg, spec, run.path, resumed=bool(history))
    if algo.generation < generations:
        emit(f"evaluating generation {algo.generation}: {algo.population_size} networks x "
             f"{spec.steps} steps each (a line per finished generation follows)")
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
            _writing(run, f"generation {result.generation}", run.write_generation,
                     history, timing, result, best, algo.state_dict())
            recorder.log_generation(result, wall)
            if replays is not None and recorder.replay_due(result.generation):
                replays.submit(result.generation, result.best_genome, seed)
            done_here += 1
            per_gen = (time.perf_counter() - t_start) / done_here
            emit(runinfo.progress_line(row, generations, len(genomes) / wall,
                                       per_gen * (generations - algo.generation)))
    except KeyboardInterrupt:
        if run.checkpoint.exists():
            print(f"\ninterrupted: generation {algo.generation} is checkpointed; continue with "
                  f"{runinfo.tool('python')} -m ens3_mj.evolve resume={run.path}",
                  file=sys.stderr)
        else:
            print("\ninterrupted before generation 0 finished: nothing was checkpointed, so "
                  "there is nothing to resume; start the run again", file=sys.stderr)
        return 130
    finally:
        if replays is not None:
            replays.close()
        evaluator.close()
        recorder.close()
    _, plot_note = runinfo.summary_png(run.path)
    emit(runinfo.summary_text(cfg, run.path, best, history, time.perf_counter() - t_start,
                              getattr(recorder, "path", None), plot_note))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    run_cli(main)
