"""`python -m ens3_mj.bench [quick=true] [task=both]`: the evaluator against the same work in C.

Each task's world (obstacle, then light; `task=` picks one) is measured at its defaults with
one realistic population and one seed, side by side in one process (each figure the median
of `reps` interleaved repetitions, so a neighbour's load hits all of them alike):

  population    ens3_mj/_bench/population.json (obstacle), population_light.json (light):
                genomes from the generations of a real evolution run in that world (the
                file's `made_by` gives the command)
  limit         the same work in C: the wheel commands the evaluator sent in these very
                episodes, replayed open loop with `mujoco.rollout` from the same start states:
                a physics-only replay plus the 40 rangefinder casts of the control steps where
                the evaluator cast them (it skips them where nothing is in range, `RayCull`),
                costed from a replay that casts in every physics step (`sensing_model`): the
                evaluator's C work; the replay reproduces the evaluator's poses bit for bit
                (checked every run). On 1 thread and on `workers` threads
  composer      the `ens3_mj.load(task)` Environment loop with the same networks
  evaluator     `LocalEvaluator` (1 worker, in process) and `PoolEvaluator` (`workers`)
  many starts   one genome from 8 starts with traces (the analysis and reproduce path):
                `Rollout.run` one start after another against `Rollout.run_starts`

so evaluator/limit is the share of the machine's C floor the evaluator reaches (the median
of the repetitions' ratios: each repetition times the two one after the other). It prints
control steps per second, the ratios, the peak memory per worker, an estimate of a paper-scale
obstacle run (200 generations x 50 x 5000 steps) and, without quick=true, the wall time of one
such run (`python -m ens3_mj.evolve task=obstacle`, skip it with paper=false), then the CPU
model and the free parallelism. The last lines are
one line per task, `ratios TASK: evaluator/limit=R scaling=S vs_composer=C`.

    python -m ens3_mj.bench quick=true          # about a minute
    python -m ens3_mj.bench paper=false         # a few minutes
    python -m ens3_mj.bench paper=false reps=5 population=50 steps=5000
"""

from __future__ import annotations

import copy
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from .cli import Key, key_table, parse_keys, print_help, wants_help
from .config import TaskSpec, load_spec
from .ens3.genome import Genome
from .ens3.network import Network
from .errors import UserError, run_cli
from .evaluation import (
    LocalEvaluator,
    Lockstep,
    PoolEvaluator,
    Rollout,
    default_workers,
    network_inputs,
)
from .runinfo import cpu_model

OUTPUTS = ["motor_left", "motor_right"]
PAPER = {"generations": 200, "population": 50, "steps": 5000}


KEYS = (
    Key("quick", bool, False, "a small version (about a minute): fewer steps and repetitions"),
    Key("task", str, "both", "the world(s) measured: obstacle, light or both",
        choices=("both", "obstacle", "light")),
    Key("paper", bool, True, "also time one paper-scale evolve run (not with quick=true)"),
    Key("population", int, 50, "genomes taken from the bench population", lo=1),
    Key("steps", int, None, "control steps per episode", lo=0, shown="5000, quick: 1000"),
    Key("reps", int, None, "interleaved repetitions of every figure", lo=0,
        shown="3, quick: 1"),
    Key("seed", int, 0, "episode seed", lo=0),
    Key("workers", int, 0, "threads and processes of the parallel figures (0 = one per core)",
        lo=0),
    Key("composer_steps", int, None, "steps of the composer Environment loop", lo=0,
        shown="6000, quick: 2000"),
)


def parse(argv: list[str]) -> dict:
    if wants_help(argv):
        raise SystemExit(print_help(__doc__.rstrip() + "\n\n" + key_table(KEYS), "obstacle",
                                    heading="The world and the networks come from "
                                            "task=obstacle:"))
    opts = dict(parse_keys(argv, KEYS).values)
    q = opts["quick"]
    opts["steps"] = opts["steps"] or (1000 if q else 5000)
    opts["reps"] = opts["reps"] or (1 if q else 3)
    opts["composer_steps"] = opts["composer_steps"] or (2000 if q else 6000)
    opts["workers"] = opts["workers"] or default_workers()
    return opts


#: the shipped population of each task (genomes of a real evolution run in that world)
POPULATIONS = {"obstacle": Path(__file__).parent / "_bench" / "population.json",
               "light": Path(__file__).parent / "_bench" / "population_light.json"}
TASKS = tuple(POPULATIONS)


def bench_population(n: int | None = None, task: str = "obstacle") -> tuple[list[Genome], str]:
    """The shipped population of `task` (ens3_mj/_bench/population*.json: genomes of a real
    evolution run in that world; its `made_by` says how it was made), the first `n` of it (all
    when None or more), and that description."""
    path = POPULATIONS[task]
    doc = json.loads(path.read_text())
    genomes = [Genome.from_dict(g, where=f"{path.name} genome {k}")
               for k, g in enumerate(doc["genomes"])]
    return genomes[:n] if n else genomes, doc["made_by"]


# -- the measurements ------------------------------------------------------------------------

def sensing_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of `model` that computes its sensors (the 40 rangefinders and 4 wheel sensors)
    in every physics step: twice per control step, where the evaluator casts once.

    The same-work limit is the mean of a physics-only replay and a replay on this copy, i.e.
    2 physics steps and 1 set of casts per control step: the evaluator's C work. (MuJoCo's
    sensor `interval` could cast once per control step in one replay, but the history buffer
    it needs adds about 5 % to every mj_step: work the evaluator does not do.) Sensors feed
    nothing back, so both replays give the same trajectory.
    """
    out = copy.copy(model)
    out.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    return out


def limit_time(model: mujoco.MjModel, sensing: mujoco.MjModel, episodes: list[Recorded],
               substeps: int, threads: int = 1, clock=time.perf_counter,
               cast: float = 1.0) -> float:
    """Seconds of the same work in C: the physics-only replay plus the share `cast` of the
    control steps' sets of casts (the evaluator skips the others: `RayCull`), a set being
    1/substeps of what the replay casting in every physics step adds; with 2 physics steps
    per control step and every set cast, (physics-only + casting) / 2."""
    t_physics, _ = replay(model, episodes, substeps, threads, clock)
    t_sensing, _ = replay(sensing, episodes, substeps, threads, clock)
    return t_physics + cast * (t_sensing - t_physics) / substeps


@dataclass
class Recorded:
    """One evaluator episode as open-loop work: its start state and the wheel commands it
    sent, one row per control step."""

    qpos: np.ndarray  # after the evaluator's reset (mj_resetData, start pose, mj_forward)
    warmstart: np.ndarray
    ctrl: np.ndarray  # (steps, 2)
    trace: dict[str, np.ndarray]

    def state(self, model: mujoco.MjModel) -> np.ndarray:
        """The start as `model`'s mjSTATE_FULLPHYSICS."""
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS
        d = mujoco.MjData(model)
        d.qpos[:] = self.qpos
        state = np.empty(mujoco.mj_stateSize(model, full))
        mujoco.mj_getState(model, d, state, full)
        return state


def record_controls(spec: TaskSpec, model: mujoco.MjModel, genomes: list[Genome], seed: int
                    ) -> tuple[list[Recorded], float]:
    """Run the evaluator with traces (untimed) and keep what an open-loop replay needs; and
    the share of its control steps that cast the IR rays (the others were culled)."""
    engine = Lockstep(spec, model=model)
    results = engine.run(genomes, seed, trace=True)
    cast = 1.0 - engine.culled / max(1, sum(r.steps for r in results))
    ep = engine.episode
    d = mujoco.MjData(model)
    out = []
    for r in results:
        mujoco.mj_resetData(model, d)
        ep.start(d, r.start_pose)  # the evaluator's start: reset, pose, mj_forward
        out.append(Recorded(d.qpos.copy(), d.qacc_warmstart.copy(), r.trace["wheel_ctrl"],
                            r.trace))
    return out, cast


def _replay_one(r: mj_rollout.Rollout, model: mujoco.MjModel, data: mujoco.MjData,
                work: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    state, control, warmstart = work
    return r.rollout(model, data, state, control, initial_warmstart=warmstart)


def replay(model: mujoco.MjModel, episodes: list[Recorded], substeps: int, threads: int = 1,
           clock=time.perf_counter) -> tuple[float, list[tuple[np.ndarray, np.ndarray]]]:
    """Wall time of replaying every episode open loop in C (`mujoco.rollout`, one call per
    episode: episodes differ in length) on `threads` threads, and the (state, sensordata)
    of each.
    `clock` times it (`time.thread_time` on 1 thread: CPU time, which a neighbour's load
    disturbs less than the wall clock). `model` is the evaluator's model or its
    `sensing_model` copy."""
    from concurrent.futures import ThreadPoolExecutor

    jobs = [(rec.state(model)[None], np.repeat(rec.ctrl, substeps, axis=0)[None],
             rec.warmstart[None]) for rec in episodes]  # prepared outside the timing
    parts = [jobs[k::threads] for k in range(threads)]

    def work(part: list) -> tuple[float, list]:
        d = mujoco.MjData(model)
        with mj_rollout.Rollout(nthread=0) as r:
            if part:  # warm-up
                _replay_one(r, model, d, (part[0][0], part[0][1][:, :2], part[0][2]))
            t0 = clock()
            res = [_replay_one(r, model, d, job) for job in part]
            return clock() - t0, res

    if threads == 1:
        wall, res = work(jobs)
        return wall, res
    t0 = time.perf_counter()
    with ThreadPoolExecutor(threads) as pool:  # rollout releases the GIL while in C
        outs = list(pool.map(work, parts))
    wall = time.perf_counter() - t0
    res = [None] * len(episodes)
    for k, (_, part_res) in enumerate(outs):
        res[k::threads] = part_res
    return wall, res


def replay_poses(model: mujoco.MjModel, states: np.ndarray) -> np.ndarray:
    """(n, 3) robot poses (x, y, yaw as `Episode.pose`) of rollout states (n, nstate)."""
    from .episode import ROBOT

    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, ROBOT)
    a = 1 + int(model.jnt_qposadr[model.body_jntadr[root]])  # state = [time, qpos, ...]
    return np.array([(float(q[a]), float(q[a + 1]), 2.0 * math.atan2(q[a + 6], q[a + 3]))
                     for q in states])


def composer_rate(task_overrides: list[str], genomes: list[Genome], seed: int,
                  budget: int, task: str = "obstacle") -> float:
    """Control steps/s of the dm_control Environment loop with the networks, up to `budget`
    control steps in all (long episodes are cut there: the rate per step is what counts)."""
    from .tasks import load

    env = load(task, seed=seed, overrides=task_overrides)
    spec = env.task.spec
    steps, wall = 0, 0.0
    for g in genomes:
        if steps >= budget:
            break
        net = Network(g)
        net.reset()
        ts = env.reset()
        t0 = time.process_time()  # CPU time, as the 1-worker evaluator it is compared with
        while not ts.last() and steps < budget:
            ts = env.step(net.step(network_inputs(spec, ts.observation["proximity"],
                                                  ts.observation["light"])))
            steps += 1
        wall += time.process_time() - t0
    return steps / wall


def evaluator_rate(ev, genomes: list[Genome], seed: int, clock=time.perf_counter
                   ) -> tuple[float, list, float]:
    t0 = clock()
    results = ev.run(genomes, seed)
    wall = clock() - t0
    return sum(r.steps for r in results) / wall, results, wall


def starts_rates(spec: TaskSpec, model: mujoco.MjModel, genome: Genome, seeds: list[int]
                 ) -> tuple[float, float, bool]:
    """Control steps/s of one genome from many starts with traces: one rollout after another,
    then all in one batch (`run_starts`); and whether the two gave the same numbers."""
    ro = Rollout(spec, model=model)
    t0 = time.perf_counter()
    one = [ro.run(genome, s, trace=True) for s in seeds]
    t1 = time.perf_counter()
    batch = ro.run_starts(genome, seeds, trace=True)
    t2 = time.perf_counter()
    steps = sum(r.steps for r in one)
    same = all(a.fitness == b.fitness and np.array_equal(a.trace["pose"], b.trace["pose"])
               for a, b in zip(one, batch, strict=True))
    return steps / (t1 - t0), steps / (t2 - t1), same


def protocol_cost(local: LocalEvaluator, pop: list[Genome], seed: int, fitness: list[float]
                  ) -> tuple[float, float, int]:
    """What the evaluation protocol (docs/fitness.md) costs on this population, in CPU time
    relative to one generation of one episode: K = 3 episodes per evaluation, and the
    validation of the generation's best on the 10 fixed episodes (a fresh, uncached pick)."""
    from .evaluation.protocol import Episodes, Validator

    clock = time.process_time
    t0 = clock()
    local.evaluate(pop, seed)
    one = clock() - t0
    t0 = clock()
    Episodes(local, 3).evaluate(pop, seed)
    k3 = clock() - t0
    v = Validator(Episodes(local), 10, 1)
    t0 = clock()
    pick = v.pick(pop, fitness)
    val = clock() - t0
    steps = sum(r.steps for r in local.evaluate([pop[pick.index]] * 10, v.seeds))
    return k3 / one, val / one, steps


def _burn(n: int) -> float:
    t0 = time.perf_counter()
    x = 0
    for i in range(n):
        x += i
    return time.perf_counter() - t0


def free_parallelism(workers: int, n: int = 3_000_000) -> float:
    """How many cores this machine gives us right now: the same CPU-bound loop in `workers`
    processes at once against one alone (a shared machine may give fewer than it has)."""
    import multiprocessing as mp

    one = _burn(n)
    with mp.get_context("forkserver").Pool(workers) as pool:
        pool.map(_burn, [1000] * workers)
        t0 = time.perf_counter()
        pool.map(_burn, [n] * workers)
        wall = time.perf_counter() - t0
    return workers * one / wall


def paper_run(workers: int) -> tuple[float, str]:
    """Wall time of one paper-scale obstacle run with the evolve command."""
    out = Path(tempfile.mkdtemp(prefix="ens3-bench-paper-"))
    cmd = [sys.executable, "-m", "ens3_mj.evolve", "task=obstacle", f"workers={workers}",
           "log=none", f"out={out / 'run'}", f"generations={PAPER['generations']}",
           f"population={PAPER['population']}", f"steps={PAPER['steps']}"]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise UserError(f"the paper-scale run failed: {proc.stderr.strip()[-300:]}")
    return wall, str(out / "run")


def main(argv: list[str]) -> int:
    o = parse(argv)
    workers = o["workers"]
    cpu = cpu_model()
    print(f"machine: {cpu}, {os.cpu_count()} cores; python {platform.python_version()}, "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}; load average "
          f"{os.getloadavg()[0]:.2f}")
    probe = free_parallelism(workers) if workers > 1 else 1.0
    print(f"free parallelism now: {probe:.2f} of {workers} cores (the same loop in {workers} "
          "processes at once against one; < the core count means a neighbour is busy)")
    tasks = TASKS if o["task"] == "both" else (o["task"],)
    ratios = {}
    for task in tasks:
        ratios[task] = bench_task(task, o)
    probe_end = free_parallelism(workers) if workers > 1 else 1.0
    print(f"cpu: {cpu}; free parallelism {probe:.2f} before, {probe_end:.2f} after (of "
          f"{workers}); load average {os.getloadavg()[0]:.2f}")
    for task, (per_core, scaling, vs_composer) in ratios.items():
        print(f"ratios {task}: evaluator/limit={per_core:.2f} scaling={scaling:.2f} "
              f"vs_composer={vs_composer:.1f}")
    return 0


def bench_task(task: str, o: dict) -> tuple[float, float, float]:
    """Every figure of one task's world, printed as one block; returns (evaluator/limit,
    scaling, evaluator/composer)."""
    overrides = [f"steps={o['steps']}"]
    spec = load_spec(task, overrides)
    workers, seed, reps = o["workers"], o["seed"], o["reps"]
    pop, made_by = bench_population(o["population"], task)
    print(f"\n== world: {task} (defaults), population {len(pop)} from "
          f"{POPULATIONS[task].name} ({made_by}), steps {o['steps']}, seed {seed}, "
          f"{spec.substeps} physics steps per control step, {reps} repetition(s), {workers} "
          "workers")
    local = LocalEvaluator(spec)
    pool = PoolEvaluator(spec, workers) if workers > 1 else None
    model = local.engine.model
    # the same work in C: the evaluator's own wheel commands of these episodes, replayed open
    # loop with the same rangefinder casts per control step
    recorded, cast = record_controls(spec, model, pop, seed)
    sensing = sensing_model(model)
    _, replayed = replay(sensing, recorded, spec.substeps, 1)
    same_work = all(np.array_equal(replay_poses(sensing, st[0, spec.substeps - 1::spec.substeps]),
                                   rec.trace["pose"][1:])
                    for rec, (st, _) in zip(recorded, replayed, strict=True))
    # warm-up: start the pool workers (model compiled once in each) and touch every path
    local.run(pop[:2], seed)
    if pool is not None:
        pool.run(pop[: 2 * workers], seed)
    rates: dict[str, list[float]] = {k: [] for k in ("limit1", "limitN", "composer", "eval1",
                                                     "evalN", "starts1", "startsB",
                                                     "eval1_wall", "limit1_wall")}
    start_seeds = [seed + 100 + k for k in range(8)]
    identical = True
    ref = None
    for _ in range(reps):
        # 1 worker and 1 thread in CPU time (this process, this thread): a neighbour's load
        # disturbs it far less than the wall clock; the pool and threads in wall time, and
        # the scaling from wall times only
        w0 = time.perf_counter()
        r1, res1, _ = evaluator_rate(local, pop, seed, time.process_time)
        rates["eval1"].append(r1)
        rates["eval1_wall"].append(sum(r.steps for r in res1) / (time.perf_counter() - w0))
        control_steps = sum(r.steps for r in res1)
        if ref is None:
            ref = [r.fitness for r in res1]
        identical &= [r.fitness for r in res1] == ref
        rates["limit1"].append(control_steps / limit_time(model, sensing, recorded,
                                                          spec.substeps, 1, time.thread_time,
                                                          cast))
        rates["limit1_wall"].append(control_steps / limit_time(model, sensing, recorded,
                                                               spec.substeps, 1, cast=cast))
        if pool is not None:
            rn, resn, _ = evaluator_rate(pool, pop, seed)
            rates["evalN"].append(rn)
            identical &= [r.fitness for r in resn] == ref
            rates["limitN"].append(control_steps / limit_time(model, sensing, recorded,
                                                              spec.substeps, workers,
                                                              cast=cast))
        rates["composer"].append(composer_rate(overrides, pop, seed, o["composer_steps"],
                                               task))
        s1, sb, same = starts_rates(spec, model, pop[-1], start_seeds)
        rates["starts1"].append(s1)
        rates["startsB"].append(sb)
        identical &= same
    protocol = protocol_cost(local, pop, seed, [r.fitness for r in res1])
    med = {k: statistics.median(v) if v else float("nan") for k, v in rates.items()}
    if pool is None:
        med["evalN"], med["limitN"] = med["eval1_wall"], med["limit1_wall"]
    lengths = sorted(r.steps for r in res1)
    moving = np.concatenate([rec.ctrl for rec in recorded])
    still = float(np.mean(np.all(moving == 0.0, axis=1)))
    mem_local = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    mem_workers = [s["maxrss_kb"] / 1024 for s in pool.stats()] if pool is not None else []
    local.close()
    if pool is not None:
        pool.close()

    print(f"episodes: {control_steps} control steps in all, lengths min {lengths[0]} median "
          f"{lengths[len(lengths) // 2]} max {lengths[-1]}, {sum(r.collided for r in res1)} "
          f"of {len(lengths)} ended at a collision; both wheels at 0 in {still:.0%} of the "
          "control steps")
    print(f"same work: the open-loop C replay of the evaluator's wheel commands (mujoco.rollout;"
          f" limit = {spec.substeps} physics steps + the 40 casts in the {cast:.1%} of the "
          f"control steps where the evaluator casts them) reproduces its poses bit for bit: "
          f"{same_work}" + ("; the lines of sight to the lamps (one mj_ray per lamp and step) "
                            "are evaluator work outside the limit" if spec.uses_light else ""))
    print(f"{'':34s}{'control steps/s':>16s}{'us/step':>10s}")
    rows = [("limit: same work in C, 1 thread*", "limit1"),
            (f"limit: same work in C, {workers} thr", "limitN"),
            ("composer Environment loop*", "composer"),
            ("evaluator, 1 worker*", "eval1"),
            (f"evaluator, {workers} workers", "evalN"),
            ("8 starts, one by one (traced)", "starts1"),
            ("8 starts, run_starts (traced)", "startsB")]
    for label, k in rows:
        per = 1e6 * workers / med[k] if k in ("limitN", "evalN") else 1e6 / med[k]
        print(f"{label:34s}{med[k]:16.0f}{per:10.1f}" + ("  (per core)" if k in ("limitN",
                                                                              "evalN") else ""))
    print("(* CPU time of this process or thread; the others wall-clock time)")
    print(f"results identical across repetitions, worker counts and start batching: "
          f"{identical}")
    print(f"many starts: run_starts {med['startsB'] / med['starts1']:.2f}x one rollout after "
          "another")
    # each repetition's evaluator and limit ran one after the other: their ratio cancels the
    # slow swings of a shared machine, which the ratio of two medians would mix in
    pairs = sorted(e / lim for e, lim in zip(rates["eval1"], rates["limit1"], strict=True))
    per_core = statistics.median(pairs)
    print(f"evaluator/limit (share of the same-work C floor): 1 worker / 1 thread {per_core:.2f}"
          f" (CPU time, median of the repetitions' ratios, {pairs[0]:.2f} to {pairs[-1]:.2f};"
          f" wall {med['eval1_wall'] / med['limit1_wall']:.2f}), {workers} workers / "
          f"{workers} threads {med['evalN'] / med['limitN']:.2f} (target >= 0.85)")
    scaling = med["evalN"] / med["eval1_wall"]
    print(f"scaling on {workers} workers (wall clock): {scaling:.2f}x (target >= 1.8x); limit "
          f"scales {med['limitN'] / med['limit1_wall']:.2f}x; 1 worker in wall time "
          f"{med['eval1_wall']:.0f} control steps/s")
    vs_composer = med["eval1"] / med["composer"]
    print(f"evaluator/composer: {vs_composer:.1f}x (target >= 5x)")
    k3, val, val_steps = protocol
    print(f"protocol (CPU time, 1 worker, this population): episodes=3 costs {k3:.2f}x a "
          f"generation of 1 episode; validating the generation's best on 10 fixed episodes "
          f"{val:.2f} of a generation ({val_steps} control steps; a pick validated before is "
          "cached and costs nothing)")
    print(f"peak memory: this process {mem_local:.0f} MiB; per worker "
          + (", ".join(f"{m:.0f}" for m in mem_workers) or "-") + " MiB")
    total = PAPER["generations"] * PAPER["population"] * PAPER["steps"]
    frac = control_steps / (len(pop) * o["steps"])
    print(f"paper-scale {task} run ({PAPER['generations']} generations x "
          f"{PAPER['population']} x {PAPER['steps']} steps = {total / 1e6:.0f}M steps at most): "
          f"estimate {total / med['evalN'] / 60:.1f} min if every episode ran to the end, "
          f"{total * frac / med['evalN'] / 60:.1f} min at this population's "
          f"{frac:.0%}" + (" (target <= 15 min)" if task == "obstacle" else ""))
    if not o["quick"] and o["paper"] and task == "obstacle":
        wall, where = paper_run(workers)
        print(f"paper-scale obstacle run measured: {wall / 60:.1f} min on {workers} workers "
              f"({where})")
    return per_core, scaling, vs_composer


if __name__ == "__main__":
    run_cli(main)
