"""Where one control step of the lagged order goes (BENCHMARKS.md, issue 13, fourth pass).

    python benchmarks/sections.py [task=obstacle|light] [steps=2000] [reps=3]

On the bench's world of the task (its shipped population, seed 0), one `Lockstep` batch of 50
(the Batch path): wall-clock timers (`time.perf_counter`, 0.12 us a call here;
`time.thread_time` costs 0.86 us and would add several us per control step) around the parts
of `_step_lagged`, then the same-work limit (`bench.limit_time`) in the same process. Figures
in us per robot and control step; each part is inclusive of the parts it calls (`_commands`
holds `_network`). Wall-clock: run it on a quiet machine.
Nothing is written; the timers wrap the methods of this process only.
"""

from __future__ import annotations

import collections
import time

from ens3_mj import bench
from ens3_mj.cli import Key, parse_keys
from ens3_mj.config import load_spec
from ens3_mj.errors import run_cli
from ens3_mj.evaluation import Lockstep, lagged

PARTS = {
    lagged.LaggedOrder: ("_step_lagged", "_step_lagged_loop", "_bstep", "_own_substep",
                         "_read_and_score", "_commands", "_last_sensing", "_read_light"),
    Lockstep: ("_network", "_fill", "_finish"),
}


KEYS = (Key("task", str, "obstacle", "the world: obstacle or light",
            choices=("obstacle", "light")),
        Key("steps", int, 2000, "control steps per episode", lo=1),
        Key("reps", int, 3, "repetitions", lo=1))


def main(argv: list[str]) -> int:
    opts = parse_keys(argv, KEYS).values
    steps, reps = opts["steps"], opts["reps"]
    spec = load_spec(opts["task"], [f"steps={steps}"])
    pop, _ = bench.bench_population(50, opts["task"])
    engine = Lockstep(spec)
    spent: collections.Counter = collections.Counter()
    clock = time.perf_counter

    def timed(f, name):
        def wrapper(*a, **k):
            t0 = clock()
            try:
                return f(*a, **k)
            finally:
                spent[name] += clock() - t0
        return wrapper

    for cls, names in PARTS.items():
        for name in names:
            setattr(cls, name, timed(getattr(cls, name), name))
    engine.run(pop[:4], 0)  # warm-up
    recorded, cast = bench.record_controls(spec, engine.model, pop, 0)
    sensing = bench.sensing_model(engine.model)
    n_limit = sum(len(r.ctrl) for r in recorded)
    for rep in range(reps):
        spent.clear()
        t0 = clock()
        res = engine.run(pop, 0)
        total = clock() - t0
        n = sum(r.steps for r in res)
        limit = bench.limit_time(engine.model, sensing, recorded, spec.substeps, 1, clock, cast)
        print(f"rep {rep}: evaluator {1e6 * total / n:.2f} us per robot and control step, "
              f"limit {1e6 * limit / n_limit:.2f} (same process, just after)")
        for name, s in spent.most_common():
            print(f"  {name:18s} {1e6 * s / n:6.2f}")
    return 0


if __name__ == "__main__":
    run_cli(main)
