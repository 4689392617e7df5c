"""Side-by-side figures for the default 2-worker pool (BENCHMARKS.md, issue 13, fourth pass).

    python benchmarks/pool_ab.py [steps=1000] [reps=5]

On the bench's world, population and seed (`python -m ens3_mj.bench`), in one process, each
variant run alternately with the others `reps` times (median and min):

  split   control steps of each worker's share when the pool deals the 50 genomes in
          consecutive halves (the pool until this pass) or round the workers like cards
  batch   one Lockstep batch of 25 genomes (a 2-worker pool's share), CPU time per control
          step with the lagged order on a `mujoco.batch.Batch` (BATCH_MIN forced to 1)
          against the per-MjData loop (BATCH_MIN forced above the batch), results compared
  pool    `PoolEvaluator(workers=2)` wall time, consecutive against dealt shares, beside the
          1-worker evaluator's wall time (scaling) and the free parallelism before and after

Prints one line per figure; nothing is written.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np

from ens3_mj import bench
from ens3_mj.cli import Key, parse_keys
from ens3_mj.config import load_spec
from ens3_mj.errors import run_cli
from ens3_mj.evaluation import LocalEvaluator, Lockstep, PoolEvaluator
from ens3_mj.evaluation import engine as engine_mod


class ConsecutivePool(PoolEvaluator):
    """The pool as it dealt before this pass: worker 0 the first stretch of the call."""

    def _dealt(self, n: int) -> list[int]:
        return list(range(n))


KEYS = (Key("steps", int, 1000, "control steps per episode", lo=1),
        Key("reps", int, 5, "alternations of the variants", lo=1))


def shares(pool: PoolEvaluator, n: int) -> tuple[list[int], list[int]]:
    """The genomes each of a 2-worker pool's workers is sent first, from the pool's own
    order and batch size (all of them for the bench population: shares = 1)."""
    order, limit = pool._dealt(n), pool._in_flight(n)
    return order[:limit], order[limit:2 * limit]


def stats(xs: list[float]) -> str:
    return f"median {statistics.median(xs):.2f} min {min(xs):.2f}"


def main(argv: list[str]) -> int:
    opts = parse_keys(argv, KEYS).values
    steps, reps = opts["steps"], opts["reps"]
    spec = load_spec("obstacle", [f"steps={steps}"])
    pop, _ = bench.bench_population(50)
    seed = 0
    print(f"cpu {bench.cpu_model()}, load average {os.getloadavg()[0]:.2f}, steps {steps}, "
          f"reps {reps}")
    probe = bench.free_parallelism(2)
    print(f"free parallelism before: {probe:.2f} of 2")

    local = LocalEvaluator(spec)
    ref = local.run(pop, seed)
    lengths = np.array([r.steps for r in ref])
    pools = {"consecutive": ConsecutivePool(spec, 2), "dealt": PoolEvaluator(spec, 2)}
    halves = {name: shares(p, len(pop)) for name, p in pools.items()}
    for name, (a, b) in halves.items():
        sa, sb = int(lengths[a].sum()), int(lengths[b].sum())
        print(f"split {name}: worker shares {sa} / {sb} control steps, the larger "
              f"{max(sa, sb) / (sa + sb):.3f} of the work")

    # one worker's share (25 of the 50): the Batch path against the loop, CPU time, alternately
    eng = Lockstep(spec, model=local.engine.model)
    keep = engine_mod.BATCH_MIN
    per: dict[str, list[float]] = {}
    for _ in range(reps):
        for share in ("evens", "odds"):
            idx = halves["dealt"][0 if share == "evens" else 1]
            genomes = [pop[k] for k in idx]
            out = {}
            for path, bmin in (("batch", 1), ("loop", 10 ** 6)):
                engine_mod.BATCH_MIN = bmin
                t0 = time.thread_time()
                res = eng.run(genomes, seed)
                dt = time.thread_time() - t0
                n = sum(r.steps for r in res)
                per.setdefault(f"{share} {path}", []).append(1e6 * dt / n)
                out[path] = [(r.fitness, r.steps, r.collided, r.failed) for r in res]
            assert out["batch"] == out["loop"], "the Batch and the loop disagree"
    engine_mod.BATCH_MIN = keep
    for share in ("evens", "odds"):
        b, lp = per[f"{share} batch"], per[f"{share} loop"]
        ratio = [x / y for x, y in zip(b, lp, strict=True)]
        print(f"batch of 25 ({share}): Batch {stats(b)} us, loop {stats(lp)} us per control "
              f"step (CPU); Batch/loop {stats(ratio)}; results equal")

    # the pool: consecutive against dealt shares, wall time, with the 1-worker figure
    for p in pools.values():
        p.run(pop[:4], seed)  # start the workers
    walls: dict[str, list[float]] = {}
    total = int(lengths.sum())
    for _ in range(reps):
        t0 = time.perf_counter()
        local.run(pop, seed)
        walls.setdefault("1 worker", []).append(time.perf_counter() - t0)
        for name, p in pools.items():
            t0 = time.perf_counter()
            res = p.run(pop, seed)
            walls.setdefault(name, []).append(time.perf_counter() - t0)
            assert [r.fitness for r in res] == [r.fitness for r in ref]
    for p in pools.values():
        p.close()
    one = walls["1 worker"]
    for name in ("1 worker", "consecutive", "dealt"):
        w = walls[name]
        scale = [a / b for a, b in zip(one, w, strict=True)]
        print(f"pool {name}: {stats(w)} s wall, {total / statistics.median(w):.0f} control "
              f"steps/s, scaling over 1 worker {stats(scale)}")
    print(f"free parallelism after: {bench.free_parallelism(2):.2f} of 2; load average "
          f"{os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    run_cli(main)
