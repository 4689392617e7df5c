"""`python -m ens3_mj.evolve task=light [key=value ...]`: run an ENS3 experiment.

    python -m ens3_mj.evolve task=obstacle seed=3 generations=100 workers=2 out=runs/obs3
    python -m ens3_mj.evolve resume=runs/obs3            # continue a stopped run
    python -m ens3_mj.evolve task=obstacle seed=0,1,2    # a seed sweep: a folder per seed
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

import math
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from . import progress, runinfo
from .algorithms import Algorithm, check_algorithm, create_algorithm, restore_algorithm
from .cli import emit, wants_help
from .cli import print_help as cli_help
from .config import TaskSpec, check_overrides, compose, to_dict, validate_config
from .ens3.algorithm import ENS3Config, GenerationResult, ens3_config  # noqa: F401 - re-exported
from .errors import Terminated, UserError, run_cli
from .observers import Generation, ProgressLine, RecordingObserver, RunWriter, writing
from .rundir import (  # noqa: F401 - CHECKPOINT_* and RunDir: re-exported for older imports
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    HISTORY_COLUMNS,
    HISTORY_REQUIRED,
    RESUME_KEYS,
    HistoryRow,
    RunDir,
)
from .safety import RunLock, check_fingerprint, config_fingerprint, validate_checkpoint

OUTPUTS = ["motor_left", "motor_right"]


# -- configuration -------------------------------------------------------------------------

def parse_args(argv: list[str]) -> tuple[str | None, str | None, list[str], bool]:
    task, resume, rest, help_ = None, None, [], False
    for a in argv:
        if wants_help([a]):
            help_ = True
        elif a.startswith("task="):
            if task is not None:
                raise UserError(f"task is given twice (task={task} and {a}); give it once")
            task = a.split("=", 1)[1]
        elif a.startswith("resume="):
            if resume is not None:
                raise UserError(f"resume is given twice (resume={resume} and {a}); give it "
                                "once")
            resume = a.split("=", 1)[1]
        elif a == "log=none":  # all three off, unless a key below is given as well
            rest += [k for k in ("log.rrd=false", "log.spawn=false", "log.connect=null")
                     if not any(b.startswith(k.split("=")[0] + "=") for b in argv)]
        elif a.startswith("-"):
            raise UserError(f"unknown option {a!r}; overrides are key=value (see --help)")
        else:
            rest.append(a)
    return task, resume, rest, help_


def check_config(cfg: dict[str, Any], resuming: bool = False) -> None:
    """The whole config against the schema of ens3_mj.config (types, ranges, dead keys)."""
    validate_config(cfg, "config")
    TaskSpec.from_config(cfg)  # the checks that join keys (e.g. control period / timestep)
    check_algorithm(cfg, resuming)  # algorithm: ens3 | neat | cmaes and its section
    from .recording import check_log_config

    check_log_config(cfg)


def print_help(task: str) -> int:
    return cli_help(__doc__, task)


# -- the history row --------------------------------------------------------------------------

def history_row(r: GenerationResult, val_fitness: float | None = None, episodes: int = 1
                ) -> dict[str, Any]:
    """The history.csv / checkpoint row of a finished generation (ens3_mj.rundir.HistoryRow)."""
    return HistoryRow.from_result(r, val_fitness, episodes).as_row()


# -- the run ---------------------------------------------------------------------------------

def main(argv: list[str]) -> int:
    seeds, argv = seed_sweep(argv)
    if seeds is not None:
        return _sweep(seeds, argv)
    task, resume, overrides, help_ = parse_args(argv)
    if help_:
        return print_help(task or "light")
    lock = RunLock(None)
    try:
        return _main(task, resume, overrides, argv, lock)[0]
    finally:
        lock.release()  # the kernel would at exit; main() may run in a longer-lived process


#: the most runs one seed sweep may start
MAX_SWEEP = 1000


def seed_sweep(argv: list[str]) -> tuple[list[int] | None, list[str]]:
    """`seed=0,1,2` or `seed=range(A,B)` (Hydra's sweep syntax): the seeds and argv without
    that word; (None, argv) for one run."""
    import re

    words = [a for a in argv if a.startswith("seed=")]
    if len(words) != 1:
        return None, argv  # none, or given twice: the single-run checks say so
    value = words[0][5:].replace(" ", "")
    m = re.fullmatch(r"range\((\d+),(\d+)\)", value)
    if m:
        seeds = list(range(int(m.group(1)), int(m.group(2))))
    elif "," in value:
        parts = value.split(",")
        if not all(re.fullmatch(r"\d+", p) for p in parts):
            raise UserError(f"seed={words[0][5:]!r}: a seed sweep lists whole numbers "
                            "(seed=0,1,2 or seed=range(0,3))")
        seeds = [int(p) for p in parts]
    else:
        return None, argv
    if not seeds or len(set(seeds)) != len(seeds) or len(seeds) > MAX_SWEEP:
        raise UserError(f"seed={words[0][5:]!r}: a sweep needs 1..{MAX_SWEEP} different seeds")
    if any(a.startswith("resume=") for a in argv):
        raise UserError("resume= continues one run; resume each run of a sweep on its own")
    return seeds, [a for a in argv if a is not words[0]]


def _run_locked(argv: list[str]) -> tuple[int, RunDir]:
    """One run of `argv`, its run folder's lock released when it ends."""
    task, resume, overrides, _ = parse_args(argv)
    lock = RunLock(None)
    try:
        return _main(task, resume, overrides, argv, lock)
    finally:
        lock.release()


def _sweep(seeds: list[int], argv: list[str]) -> int:
    """One run folder per seed, in sequence (each run uses the workers itself); with out=DIR
    each goes to DIR/seedN, else to the default runs/TASK-seedN."""
    out = next((a[4:] for a in argv if a.startswith("out=")), None)
    rest = [a for a in argv if not a.startswith("out=")]
    emit(f"seed sweep: {len(seeds)} runs (seeds {', '.join(map(str, seeds))}), one after "
         "another")
    done: list[str] = []
    for s in seeds:
        one = [*rest, f"seed={s}", *([f"out={Path(out) / f'seed{s}'}"] if out else [])]
        code, run = _run_locked(one)
        if code != 0:
            return code
        done.append(f"seed {s}: {run.path}")
    emit("seed sweep done:\n  " + "\n  ".join(done))
    return 0


def run(task: str | None = None, overrides: Sequence[str] = (), *,
        resume: str | Path | None = None) -> RunDir:
    """One evolution in this process, exactly as `python -m ens3_mj.evolve` runs it (the same
    run folder, history and checkpoints): a new run of `task` with the Hydra `overrides`
    (`log=none` as on the command line), or the run in the folder `resume` (overrides then
    limited to generations, workers, evaluator, ray_address, log). Returns the run folder; a
    run that stopped before its last generation (Ctrl-C) is a UserError saying how to go on."""
    argv = [f"resume={resume}"] if resume is not None else [f"task={task}"] if task else []
    code, rd = _run_locked([*argv, *overrides])
    if code != 0:
        raise UserError(f"evolution of {rd.path} stopped (exit {code}); rerun to resume it")
    return rd


def _main(task: str | None, resume: str | None, overrides: list[str], argv: list[str],
          lock: RunLock) -> tuple[int, RunDir]:
    if resume is not None:
        claim = False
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
            check_overrides(overrides)
            merged = OmegaConf.merge(OmegaConf.create(cfg), OmegaConf.from_dotlist(overrides))
            cfg = to_dict(merged)
        ck = run.load_checkpoint()
        check_fingerprint(ck, fingerprint, run.config_file, RESUME_KEYS)
    else:
        cfg = to_dict(compose("light" if task is None else task, overrides))
        claim = not cfg.get("out")  # the default folder, made by this run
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
    check_config(cfg, resuming=ck is not None)
    spec = TaskSpec.from_config(cfg)
    run.fingerprint = fingerprint
    if ck is None:
        algo = create_algorithm(cfg, spec.input_labels, OUTPUTS)  # algorithm: ens3|neat|cmaes
        history: list[dict] = []
        timing: list[dict] = []
        best: dict = {"generation": -1, "fitness": -math.inf, "genome": None}
        best_train = best
    else:
        validate_checkpoint(ck, cfg, spec.input_labels, OUTPUTS, HISTORY_REQUIRED)
        try:
            algo = restore_algorithm(cfg, ck["state"])
        except (ValueError, OverflowError) as exc:
            raise UserError(f"checkpoint {run.checkpoint} holds a bad state ({exc}); the "
                            "checkpoint is corrupt: restore it or start a new run") from None
        history, timing, best = ck["history"], ck.get("timing", []), ck["best"]
        best_train = ck.get("best_train", best)
        if algo.generation >= int(cfg["generations"]):  # nothing to run: write nothing either
            emit(f"{run.path} has finished its {algo.generation} generations; nothing to "
                 f"resume (add generations=N with N > {algo.generation} to go on)")
            return 0, run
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
    writing(run, "config.yaml", run.create, cfg)
    if ck is not None or not claim:
        return evolve(cfg, spec, algo, run, history, timing, best, best_train), run
    try:
        code = evolve(cfg, spec, algo, run, history, timing, best, best_train)
    except BaseException:
        _abandon(run)
        raise
    if code != 0:
        _abandon(run)
    return code, run


def _abandon(run: RunDir) -> None:
    """A default folder whose run ended before its first checkpoint (a refused Ray address,
    Ctrl-C in generation 0) is removed again, so the next run gets the default name and the
    README's paths, not an empty folder."""
    if run.checkpoint.exists():
        return
    for f in [run.config_file, run.path / "summary.png", *run.path.glob("recording*.rrd"),
              run.lock_file]:
        f.unlink(missing_ok=True)
    for d in (run.genomes, run.path):
        try:
            d.rmdir()  # only when empty: anything else stays
        except OSError:
            pass


def evolve(cfg: dict[str, Any], spec: TaskSpec, algo: Algorithm, run: RunDir, history: list[dict],
           timing: list[dict], best: dict, best_train: dict | None = None) -> int:
    """The loop: ask, evaluate (K episodes each), tell, validate the generation's top, write
    the generation. `best` is the run's winner (by validation score when validation is on),
    `best_train` the highest training score (the paper's pick)."""
    from .algorithms.base import costs_of
    from .evaluation import make_evaluator
    from .evaluation.protocol import Episodes, ProtocolConfig, Validator
    from .evaluation.replays import BackgroundReplays
    from .recording import make_recorder

    proto = ProtocolConfig.from_config(cfg)
    if best_train is None:
        best_train = best

    generations = int(cfg["generations"])
    # the recorder first: a viewer that cannot be reached must fail before workers start
    recorder = make_recorder(cfg, spec, run.path, resumed=bool(history))
    if algo.generation < generations:
        emit(f"evaluating generation {algo.generation}: {algo.population_size} networks x "
             f"{spec.steps} steps each (a line per finished generation follows)")
    try:
        inner = make_evaluator(spec, int(cfg["workers"]), cfg["evaluator"],
                               cfg.get("ray_address"))
        evaluator = Episodes(inner, proto.episodes, proto.aggregate)
    except BaseException:
        recorder.close()  # a refused Ray address: the recording is closed, not left to exit
        raise
    validator = (Validator(evaluator, proto.validation_episodes, proto.validation_top,
                           costs_of(cfg)) if proto.validation_episodes else None)
    replays = BackgroundReplays(spec, recorder.log_replay) if recorder.replay_every else None
    # what happens with a finished generation, in this order (ens3_mj/observers.py)
    observers = [RunWriter(run, history, timing), RecordingObserver(recorder, replays),
                 ProgressLine(generations, emit)]
    t_start = time.perf_counter()
    try:
        while algo.generation < generations:
            t0 = time.perf_counter()
            seed, genomes = algo.ask()
            # a bar inside the generation (on a terminal only), cleared before its line
            with progress.bar(len(genomes) * proto.episodes, f"generation {algo.generation}",
                              "episodes") as pbar:
                inner.progress = pbar.update
                try:
                    scored = evaluator.evaluate(genomes, seed)
                finally:
                    inner.progress = None
            result = algo.tell(scored)  # EvalResult per genome
            picked = validator.pick(genomes, result.fitness) if validator else None
            wall = time.perf_counter() - t0
            if result.best_fitness > best_train["fitness"]:
                best_train = {"generation": result.generation, "fitness": result.best_fitness,
                              "genome": result.best_genome.to_dict()}
            if picked is None:
                best = best_train
            elif picked.fitness > best["fitness"]:
                best = {"generation": result.generation, "fitness": picked.fitness,
                        "genome": genomes[picked.index].to_dict(),
                        "training_fitness": result.fitness[picked.index],
                        "validation_episodes": proto.validation_episodes}
            done = Generation(result, history_row(result, None if picked is None
                                                  else picked.fitness, proto.episodes),
                              wall, seed, len(genomes), best, best_train, picked is not None,
                              algo.state_dict(), generations - algo.generation)
            for observer in observers:
                observer.generation_done(done)
    except KeyboardInterrupt as exc:
        how = f"stopped by {exc.name}" if isinstance(exc, Terminated) else "interrupted"
        code = 128 + exc.signum if isinstance(exc, Terminated) else 130
        if run.checkpoint.exists():
            print(f"\n{how}: checkpointed after generation {algo.generation - 1} (as in "
                  "history.csv); continue with "
                  f"{runinfo.tool('python')} -m ens3_mj.evolve resume={run.path}",
                  file=sys.stderr)
        else:
            print(f"\n{how} before generation 0 finished: nothing was checkpointed, so "
                  "there is nothing to resume; start the run again", file=sys.stderr)
        return code
    finally:
        evaluator.close()
        for observer in observers:
            observer.close()
    _, plot_note = runinfo.summary_png(run.path)
    emit(runinfo.summary_text(cfg, run.path, best, history, time.perf_counter() - t_start,
                              getattr(recorder, "path", None), plot_note))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    run_cli(main)
