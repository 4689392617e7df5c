"""`python -m ens3_mj.bench [quick=true]`: the evaluator against its limit and the composer loop.

Everything runs on the obstacle world with one population of evolved-looking genomes and one
seed, measured side by side in one process (each figure the median of `reps` interleaved
repetitions, so a neighbour's load hits all of them alike):

  limit         open-loop `mujoco.rollout` of the same world from the same start state, as
                many physics steps as the evaluator's episodes took, on 1 thread and on all
                cores (a control step = `substeps` physics steps; no sensing, no controller)
  composer      the `ens3_mj.load("obstacle")` Environment loop with the same networks
  evaluator     `make_evaluator` on 1 worker (in process) and on all workers (pool)
  many starts   one genome from 8 starts with traces (the analysis and reproduce path):
                `Rollout.run` one start after another against `Rollout.run_starts`

and prints control steps per second, the ratios, the peak memory per worker, an estimate of a
paper-scale obstacle run (200 generations x 50 x 5000 steps) and, without quick=true, the wall
time of one such run (`python -m ens3_mj.evolve task=obstacle`, skip it with paper=false).
The last line is `ratios: evaluator/limit=R scaling=S vs_composer=C`.

    python -m ens3_mj.bench quick=true          # under a minute
    python -m ens3_mj.bench                     # a few minutes, plus the paper-scale run
    python -m ens3_mj.bench paper=false reps=5 population=50 steps=5000
"""

from __future__ import annotations

import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from .cli import print_help, wants_help
from .config import TaskSpec, compose, load_spec, to_dict
from .ens3.genome import Genome
from .ens3.network import Network
from .ens3.variation import VariationParams, mutate
from .episode import episode_seed
from .errors import UserError, run_cli
from .evaluator import (
    LocalEvaluator,
    Lockstep,
    PoolEvaluator,
    Rollout,
    default_workers,
    network_inputs,
)

OUTPUTS = ["motor_left", "motor_right"]
PAPER = {"generations": 200, "population": 50, "steps": 5000}


def parse(argv: list[str]) -> dict:
    opts = {"quick": False, "paper": True, "population": 50, "steps": None, "reps": None,
            "seed": 0, "workers": 0, "composer_steps": None}
    for a in argv:
        if wants_help([a]):
            raise SystemExit(print_help(__doc__, "obstacle", heading=(
                "The world and the networks come from task=obstacle:")))
        key, sep, value = a.partition("=")
        if not sep or key not in opts:
            raise UserError(f"unknown argument {a!r}; use key=value with keys {', '.join(opts)}")
        if key in ("quick", "paper"):
            if value.lower() not in ("true", "false"):
                raise UserError(f"{key}={value!r} must be true or false")
            opts[key] = value.lower() == "true"
        else:
            try:
                opts[key] = int(value)
            except ValueError:
                raise UserError(f"{key}={value!r} must be a whole number") from None
    q = opts["quick"]
    opts["steps"] = opts["steps"] or (1000 if q else 5000)
    opts["reps"] = opts["reps"] or (1 if q else 3)
    opts["composer_steps"] = opts["composer_steps"] or (2000 if q else 6000)
    opts["workers"] = opts["workers"] or default_workers()
    return opts


def bench_population(spec: TaskSpec, n: int, seed: int) -> list[Genome]:
    """Networks as evolution makes them: k passes of the task's variation operator from the
    start network, k = 1..n (so from barely changed to well grown)."""
    cfg = to_dict(compose("obstacle"))
    params = VariationParams.from_mapping(cfg["variation"])
    rng = np.random.default_rng(seed)
    out = []
    g = Genome.initial(spec.input_labels, OUTPUTS)
    for _ in range(n):
        g = mutate(g, params, rng)
        out.append(g)
    return out


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


# -- the measurements ------------------------------------------------------------------------

def limit_rate(spec: TaskSpec, model: mujoco.MjModel, physics_steps: int, nbatch: int,
               threads: int, seed: int) -> float:
    """Control steps/s of open-loop mujoco.rollout over `physics_steps` physics steps."""
    ep = Lockstep(spec, model=model, slots=1).episode
    d = mujoco.MjData(model)
    mujoco.mj_resetData(model, d)
    ep.reset(d, episode_seed(seed))  # the evaluator's start state
    spec_full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec_full))
    mujoco.mj_getState(model, d, state, spec_full)
    nstep = max(1, math.ceil(physics_steps / nbatch))
    rng = np.random.default_rng(seed)
    # piecewise-constant integer wheel speeds, held for a control period, as the robot gets
    held = rng.integers(-10, 11, (nbatch, math.ceil(nstep / spec.substeps), model.nu))
    control = np.repeat(held, spec.substeps, axis=1)[:, :nstep].astype(float)
    init = np.tile(state, (nbatch, 1))
    datas = [mujoco.MjData(model) for _ in range(threads)]
    with mj_rollout.Rollout(nthread=threads if threads > 1 else 0) as r:
        r.rollout(model, datas if threads > 1 else datas[0], init[:1], control[:1, :10])
        t0 = time.perf_counter()
        r.rollout(model, datas if threads > 1 else datas[0], init, control)
        wall = time.perf_counter() - t0
    return nbatch * nstep / spec.substeps / wall


def composer_rate(task_overrides: list[str], genomes: list[Genome], seed: int,
                  budget: int) -> float:
    """Control steps/s of the dm_control Environment loop with the networks, up to `budget`
    control steps in all (long episodes are cut there: the rate per step is what counts)."""
    import ens3_mj

    env = ens3_mj.load("obstacle", seed=seed, overrides=task_overrides)
    spec = env.task.spec
    steps, wall = 0, 0.0
    for g in genomes:
        if steps >= budget:
            break
        net = Network(g)
        net.reset()
        ts = env.reset()
        t0 = time.perf_counter()
        while not ts.last() and steps < budget:
            ts = env.step(net.step(network_inputs(spec, ts.observation["proximity"],
                                                  ts.observation["light"])))
            steps += 1
        wall += time.perf_counter() - t0
    return steps / wall


def evaluator_rate(ev, genomes: list[Genome], seed: int) -> tuple[float, list, float]:
    t0 = time.perf_counter()
    results = ev.run(genomes, seed)
    wall = time.perf_counter() - t0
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
    overrides = [f"steps={o['steps']}"]
    spec = load_spec("obstacle", overrides)
    workers, seed, reps = o["workers"], o["seed"], o["reps"]
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores; python {platform.python_version()}, "
          f"mujoco {mujoco.__version__}, numpy {np.__version__}; load average "
          f"{os.getloadavg()[0]:.2f}")
    probe = free_parallelism(workers) if workers > 1 else 1.0
    print(f"free parallelism now: {probe:.2f} of {workers} cores (the same loop in {workers} "
          "processes at once against one; < the core count means a neighbour is busy)")
    print(f"world: obstacle, population {o['population']}, steps {o['steps']}, seed {seed}, "
          f"{spec.substeps} physics steps per control step, {reps} repetition(s), "
          f"{workers} workers")
    pop = bench_population(spec, o["population"], seed)
    local = LocalEvaluator(spec)
    pool = PoolEvaluator(spec, workers) if workers > 1 else None
    model = local.engine.model
    # warm-up: start the pool workers (model compiled once in each) and touch every path
    local.run(pop[:2], seed)
    if pool is not None:
        pool.run(pop[: 2 * workers], seed)
    rates: dict[str, list[float]] = {k: [] for k in ("limit1", "limitN", "composer", "eval1",
                                                     "evalN", "starts1", "startsB")}
    start_seeds = [seed + 100 + k for k in range(8)]
    identical = True
    ref = None
    for _ in range(reps):
        r1, res1, _ = evaluator_rate(local, pop, seed)
        rates["eval1"].append(r1)
        control_steps = sum(r.steps for r in res1)
        physics = control_steps * spec.substeps
        if ref is None:
            ref = [r.fitness for r in res1]
        identical &= [r.fitness for r in res1] == ref
        if pool is not None:
            rn, resn, _ = evaluator_rate(pool, pop, seed)
            rates["evalN"].append(rn)
            identical &= [r.fitness for r in resn] == ref
        rates["limit1"].append(limit_rate(spec, model, physics, len(pop), 1, seed))
        rates["limitN"].append(limit_rate(spec, model, physics, len(pop), workers, seed))
        rates["composer"].append(composer_rate(overrides, pop, seed, o["composer_steps"]))
        s1, sb, same = starts_rates(spec, model, pop[-1], start_seeds)
        rates["starts1"].append(s1)
        rates["startsB"].append(sb)
        identical &= same
    med = {k: statistics.median(v) if v else float("nan") for k, v in rates.items()}
    if pool is None:
        med["evalN"] = med["eval1"]
    lengths = sorted(r.steps for r in res1)
    mem_local = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    mem_workers = [s["maxrss_kb"] / 1024 for s in pool.stats()] if pool is not None else []
    local.close()
    if pool is not None:
        pool.close()

    print(f"episodes: {control_steps} control steps in all, lengths min {lengths[0]} median "
          f"{lengths[len(lengths) // 2]} max {lengths[-1]}, {sum(r.collided for r in res1)} "
          f"of {len(lengths)} ended at a collision")
    print(f"{'':30s}{'control steps/s':>16s}{'us/step':>10s}")
    rows = [("limit, mujoco.rollout, 1 thread", "limit1"),
            (f"limit, mujoco.rollout, {workers} thr", "limitN"),
            ("composer Environment loop", "composer"),
            ("evaluator, 1 worker", "eval1"),
            (f"evaluator, {workers} workers", "evalN"),
            ("8 starts, one by one (traced)", "starts1"),
            ("8 starts, run_starts (traced)", "startsB")]
    for label, k in rows:
        per = 1e6 * workers / med[k] if k in ("limitN", "evalN") else 1e6 / med[k]
        print(f"{label:30s}{med[k]:16.0f}{per:10.1f}" + ("  (per core)" if k in ("limitN",
                                                                              "evalN") else ""))
    print(f"results identical across repetitions, worker counts and start batching: "
          f"{identical}")
    print(f"many starts: run_starts {med['startsB'] / med['starts1']:.2f}x one rollout after "
          "another")
    per_core = med["eval1"] / med["limit1"]
    print(f"evaluator/limit per core: 1 worker / 1 thread {per_core:.2f}, {workers} workers / "
          f"{workers} threads {med['evalN'] / med['limitN']:.2f} (target >= 0.75)")
    scaling = med["evalN"] / med["eval1"]
    probe_end = free_parallelism(workers) if workers > 1 else 1.0
    print(f"scaling on {workers} workers: {scaling:.2f}x (target >= 1.8x); limit scales "
          f"{med['limitN'] / med['limit1']:.2f}x; free parallelism {probe:.2f} before, "
          f"{probe_end:.2f} after")
    vs_composer = med["eval1"] / med["composer"]
    print(f"evaluator/composer: {vs_composer:.1f}x (target >= 5x)")
    print(f"peak memory: this process {mem_local:.0f} MiB; per worker "
          + (", ".join(f"{m:.0f}" for m in mem_workers) or "-") + " MiB")
    total = PAPER["generations"] * PAPER["population"] * PAPER["steps"]
    frac = control_steps / (len(pop) * o["steps"])
    print(f"paper-scale obstacle run ({PAPER['generations']} generations x "
          f"{PAPER['population']} x {PAPER['steps']} steps = {total / 1e6:.0f}M steps at most): "
          f"estimate {total / med['evalN'] / 60:.1f} min if every episode ran to the end, "
          f"{total * frac / med['evalN'] / 60:.1f} min at this population's "
          f"{frac:.0%} (target <= 15 min)")
    if not o["quick"] and o["paper"]:
        wall, where = paper_run(workers)
        print(f"paper-scale obstacle run measured: {wall / 60:.1f} min on {workers} workers "
              f"({where})")
    print(f"ratios: evaluator/limit={per_core:.2f} scaling={scaling:.2f} "
          f"vs_composer={vs_composer:.1f}")
    return 0


if __name__ == "__main__":
    run_cli(main)
