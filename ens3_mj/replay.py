"""`python -m ens3_mj.replay RUN_DIR [key=value ...]`: record an evolved genome's behaviour.

    python -m ens3_mj.replay runs/obs3                          # best.json, as evolution saw it
    python -m ens3_mj.replay runs/obs3 generation=150 starts=5  # genomes/gen_0150.json, 5 starts
    python -m ens3_mj.replay runs/obs3 task=obstacle_test starts=8 out=gen.rrd   # generalisation

The recording has timelines `start` (episode number) and `step` (the episodes laid end to end:
start k begins at step k * (steps + 1)); see docs/rerun.md.
"""

from __future__ import annotations

import csv
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import progress
from .cli import (
    Key,
    dataclass_keys,
    help_task,
    key_table,
    parse_keys,
    print_help,
    settings_of,
    wants_help,
)
from .config import MAX_SEED, MAX_STEPS, TaskSpec, compose, to_dict
from .errors import UserError, run_cli
from .rundir import RunDir

PATH_COLORS = [(40, 120, 220), (228, 26, 28), (77, 175, 74), (152, 78, 163), (255, 127, 0),
               (166, 86, 40), (247, 129, 191), (0, 160, 160)]


@dataclass
class ReplayArgs:
    run_dir: Path
    generation: int | None = None
    task: str | None = None
    seed: int | None = None
    starts: int = 1
    steps: int | None = None
    out: Path | None = None
    spawn: bool = False


MAX_STARTS = 1000


KEYS = dataclass_keys(
    ReplayArgs,
    Key("generation", int, help="replay genomes/gen_NNNN.json", lo=0,
        shown="best.json, the best overall"),
    Key("task", help="run it in another task's arena; the robot settings stay the run's, the "
        "episode length too unless steps= is given", shown="the run's own task"),
    Key("seed", int, help="episode seed of the first start", lo=0, hi=MAX_SEED,
        shown="the seed that generation was evaluated with, so start 0 repeats what evolution "
              "saw"),
    Key("starts", int, help="K episodes with seeds S, S+1, ..., S+K-1 (K start poses)", lo=1,
        hi=MAX_STARTS),
    Key("steps", int, help="control steps per episode", lo=1, hi=MAX_STEPS, shown="the run's"),
    Key("out", Path, help="the .rrd file to write",
        shown="RUN_DIR/replay_best.rrd or replay_gen_NNNN.rrd, _TASK appended for another task"),
    Key("spawn", bool, help="also stream to a Rerun viewer started on this machine"),
)
USAGE = ("usage: python -m ens3_mj.replay RUN_DIR [generation=N] [task=NAME] [seed=S] "
         "[starts=K] [steps=T] [out=FILE.rrd] [spawn=true]")


def parse_args(argv: list[str]) -> ReplayArgs:
    parsed = parse_keys(argv, KEYS, hint=USAGE, positional=1)
    if len(parsed.positional) != 1:
        raise UserError(USAGE)
    if parsed.out is not None and parsed.out.suffix != ".rrd":
        raise UserError(f"out={str(parsed.out)!r} must name a .rrd file")
    return settings_of(ReplayArgs, parsed, run_dir=Path(parsed.positional[0]))


def _history(run_dir: Path) -> dict[int, dict[str, str]]:
    rd = RunDir(run_dir)
    if not rd.history_file.is_file():
        return {}
    try:
        return {int(r["generation"]): r for r in rd.history_rows()}
    except (KeyError, TypeError, ValueError, csv.Error):
        raise UserError(f"{rd.history_file} is corrupt (a row without a whole-number "
                        "generation); restore it, or give seed=S") from None


def _best_generation(run_dir: Path) -> int | None:
    try:
        g = RunDir(run_dir).checkpoint_data()["best"]["generation"]
    except (KeyError, TypeError):
        return None
    return g if isinstance(g, int) and not isinstance(g, bool) and g >= 0 else None


def locate_genome(args: ReplayArgs) -> tuple[Path, int | None]:
    """The genome file to replay and the generation it comes from (None if unknown)."""
    run = args.run_dir
    rd = RunDir(run)
    if args.generation is None:
        f = rd.best_file
        if not f.is_file():
            raise UserError(f"{run} has no best.json yet; let the run finish a generation or "
                            "pick one with generation=N")
        return f, _best_generation(run)
    f = rd.genome_file(args.generation)
    if not f.is_file():
        have = rd.generations()
        held = f"it holds generations {have[0]}..{have[-1]}" if have else "it holds none yet"
        raise UserError(f"{run} has no genome for generation {args.generation} "
                        f"({f.name}); {held}")
    return f, args.generation


def replay_spec(cfg: dict[str, Any], args: ReplayArgs) -> TaskSpec:
    """The run's task, or another task with the run's robot; the run's episode length unless
    steps= overrides it."""
    if args.task is None or args.task == cfg["task"]:
        c = dict(cfg)
    else:
        c = to_dict(compose(args.task))
        c["robot"] = cfg["robot"]
        c["steps"] = cfg["steps"]
    if args.steps is not None:
        c["steps"] = args.steps
    return TaskSpec.from_config(c)


#: task keys that only evolution reads (and replay's own seed, steps, out): not in its --help
EVOLUTION_ONLY = ("seed", "steps", "out", "population", "generations", "workers", "evaluator",
                  "ray_address", "algorithm", "episodes_from", "episodes", "episodes_aggregate",
                  "validation", "log", "selection", "costs", "variation", "schedule", "neat",
                  "cmaes")


def main(argv: list[str]) -> int:
    if wants_help(argv):
        return print_help(__doc__.rstrip() + "\n\n" + key_table(KEYS), help_task(argv), heading=(
            "A run's config.yaml holds these world keys, with the run's values; task= replays in "
            "another task's arena (evolution's keys, which a replay does not use, are left out)."),
            exclude=EVOLUTION_ONLY)
    args = parse_args(argv)
    if not args.run_dir.is_dir():
        what = "is not a directory" if args.run_dir.exists() else "does not exist"
        raise UserError(f"run directory {args.run_dir} {what}; give a directory written by "
                        "python -m ens3_mj.evolve")
    cfg = RunDir(args.run_dir).load_config()
    genome_file, generation = locate_genome(args)
    from .ens3.genome import Genome

    genome = Genome.load(genome_file)
    spec = replay_spec(cfg, args)
    if genome.n_outputs != 2:
        raise UserError(f"{genome_file} has {genome.n_outputs} outputs but the robot has 2 "
                        "motors (motor_left, motor_right); replay a genome evolved by ens3-mj")
    max_hidden = int(cfg["variation"]["max_hidden"])
    if genome.n_hidden > max_hidden:
        raise UserError(f"{genome_file} has {genome.n_hidden} hidden neurons, more than the "
                        f"run's variation.max_hidden={max_hidden}; it is not from this run")
    if list(genome.inputs) != spec.input_labels:
        raise UserError(f"{genome_file} has {genome.n_inputs} inputs but task={spec.name} feeds "
                        f"{len(spec.input_labels)} ({'+'.join(spec.inputs)}); pick a task with "
                        "the same sensors")
    seed = args.seed
    if seed is None:
        row = _history(args.run_dir).get(generation) if generation is not None else None
        seed = (Key("episode_seed", int, lo=0, hi=MAX_SEED).parse(row["episode_seed"]) if row
                else cfg["seed"])
    if seed + args.starts - 1 > MAX_SEED:
        raise UserError(f"seed={seed} with starts={args.starts} runs past the largest episode "
                        f"seed {MAX_SEED}; give a smaller seed=")
    out = args.out
    if out is None:
        stem = "replay_best" if args.generation is None else f"replay_gen_{args.generation:04d}"
        if spec.name != cfg["task"]:
            stem += f"_{spec.name}"
        out = args.run_dir / f"{stem}.rrd"
    record(spec, genome, seed, args.starts, out, args.spawn,
           source=f"{genome_file} (generation {generation if generation is not None else '?'})")
    from .runinfo import tool

    print(f"wrote {out}; open it with: {tool('rerun')} {out}", file=sys.stderr)
    return 0


def record(spec: TaskSpec, genome: Any, seed: int, starts: int, out: Path | None,
           spawn: bool = False, source: str = "") -> list[Any]:
    """Roll `genome` out from `starts` start poses (seeds seed, seed+1, ...) into a recording;
    returns the RolloutResults."""
    import numpy as np
    import rerun as rr

    from .evaluation import Rollout
    from .recording import (
        REPLAY_APP_ID,
        close_stream,
        default_blueprint,
        log_episode,
        log_network,
        log_scene,
        open_stream,
        replay_line,
    )
    from .recording import entities as E

    rec = open_stream(REPLAY_APP_ID, None, out, spawn=spawn,
                      blueprint=default_blueprint(spec, E.START))
    try:
        rec.send_recording_name(f"replay {spec.name}")
        log_scene(rec, spec)
        log_network(rec, genome, static=True)
        rec.log(E.REPLAY_FITNESS, rr.SeriesLines(names=["fitness"], colors=[(215, 50, 40)]),
                static=True)
        rollout = Rollout(spec)
        stride = spec.steps + 1
        results, strips = [], []
        lines = [f"### replay on {spec.name}", "", f"genome {source}: {genome.n_hidden} hidden, "
                 f"{genome.n_synapses} synapses", "", "| start | seed | fitness | steps | end |",
                 "|---|---|---|---|---|"]
        for k in progress.track(range(starts), "replay", "starts"):
            res = rollout.run(genome, seed + k, trace=True)
            results.append(res)
            log_episode(rec, spec, res, E.START, k, k * stride)
            rec.reset_time()
            rec.set_time(E.START, sequence=k)
            rec.set_time(E.STEP, sequence=k * stride)
            rec.log(E.REPLAY_FITNESS, rr.Scalars(res.fitness))
            rec.reset_time()
            if res.trace:
                strips.append(res.trace["pose"][:, :2])
            end = "failed" if res.failed else ("collided" if res.collided else "ok")
            lines.append(f"| {k} | {seed + k} | {res.fitness:.2f} | {res.steps} | {end} |")
            progress.echo(f"start {k}: seed {seed + k}  fitness {res.fitness:9.2f}  steps "
                          f"{res.steps:5d}  {end}")
        if strips:
            rec.log(E.ALL_PATHS, rr.LineStrips2D(
                strips, colors=[PATH_COLORS[k % len(PATH_COLORS)] for k in range(len(strips))],
                radii=[0.0015], labels=[f"start {k}" for k in range(len(strips))],
                show_labels=False), static=True)
        fitness = np.array([r.fitness for r in results])
        lines += ["", f"mean fitness {fitness.mean():.2f} over {starts} start(s)"]
        if results:
            lines += ["", replay_line(results[0], spec)]
        rec.log(E.SUMMARY, rr.TextDocument("\n".join(lines), media_type=rr.MediaType.MARKDOWN),
                static=True)
    finally:
        close_stream(rec)
    return results


if __name__ == "__main__":
    run_cli(main)
