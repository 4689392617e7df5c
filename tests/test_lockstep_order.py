"""Lockstep's lagged order (two MuJoCo calls per robot, used with a latency >= 1)
against its split order (three calls): the same numbers, traces and failures, bit for bit.

tests/test_evaluator.py checks both orders against the composer task; this file pins the two
orders to each other where the composer cannot go: failing rollouts, mixed seeds fed
incrementally, and the bench's population of evolved networks.
"""

from __future__ import annotations

import numpy as np
import pytest

from ens3_mj import bench
from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.evaluation import Lockstep

OUTPUTS = ["motor_left", "motor_right"]


def _pair(spec) -> tuple[Lockstep, Lockstep]:
    lagged, split = Lockstep(spec), Lockstep(spec)
    split._lagged = False
    assert lagged._lagged
    return lagged, split


def _same(a, b) -> bool:
    if (a.fitness, a.steps, a.collided, a.failed) != (b.fitness, b.steps, b.collided, b.failed):
        return False
    return a.trace.keys() == b.trace.keys() and all(
        np.array_equal(a.trace[k], b.trace[k]) for k in a.trace)


def test_lagged_order_equals_split_order_on_evolved_networks():
    spec = load_spec("obstacle", ["steps=400"])
    pop, _ = bench.bench_population()
    lagged, split = _pair(spec)
    ra, rb = lagged.run(pop, 5, trace=True), split.run(pop, 5, trace=True)
    assert sum(r.collided for r in ra) >= 5  # some end early, at a collision
    assert all(_same(a, b) for a, b in zip(ra, rb, strict=True))
    # incremental feeding with mixed seeds (the pool workers' way): per-slot tables
    for eng in (lagged, split):
        for k, g in enumerate(pop[:12]):
            eng.submit(k, g, seed=k % 3)
    da, db = lagged.drain(12), split.drain(12)
    assert all(_same(a, b) for a, b in zip(da, db, strict=True))


def test_lagged_order_reports_failures_as_the_split_order():
    # a 400 ms physics step, 2 per control step: the spinning robot blows up (mjWARN_BADQACC)
    spec = load_spec("obstacle", ["steps=300", "robot.physics_timestep=0.4",
                                  "robot.control_period=0.8"])
    spinner = Genome.initial(spec.input_labels, OUTPUTS)
    spinner.bias = {8: 3.0, 9: -3.0}
    still = Genome.initial(spec.input_labels, OUTPUTS)
    lagged, split = _pair(spec)
    for seed in (0, 1, 2):
        ra = lagged.run([still, spinner, still], seed)
        rb = split.run([still, spinner, still], seed)
        assert ra[1].failed and ra[1].steps < spec.steps
        assert not ra[0].failed and ra[0].steps == spec.steps
        assert all(_same(a, b) for a, b in zip(ra, rb, strict=True))


def test_batch_equals_the_loop_over_mjdata():
    """The lagged order through one mujoco.batch.Batch (the default from BATCH_MIN episodes
    on) against its Python loop over one MjData per robot: the same results, traces and
    failures, also for a batch that shrinks below BATCH_MIN and goes back to the loop, and for
    mixed seeds fed incrementally."""
    from ens3_mj.evaluation import engine

    spec = load_spec("obstacle", ["steps=300", "robot.physics_timestep=0.4",
                                  "robot.control_period=0.8"])
    spinner = Genome.initial(spec.input_labels, OUTPUTS)
    spinner.bias = {8: 3.0, 9: -3.0}
    still = Genome.initial(spec.input_labels, OUTPUTS)
    pop = [still, spinner] * engine.BATCH_MIN
    batch, loop = Lockstep(spec), Lockstep(spec)
    loop._batched = False
    ra, rb = batch.run(pop, 1, trace=True), loop.run(pop, 1, trace=True)
    assert batch._bt is not None and loop._bt is None  # each took its own path
    assert all(r.failed and r.steps < spec.steps for r in ra[1::2])
    assert all(_same(a, b) for a, b in zip(ra, rb, strict=True))
    spec = load_spec("obstacle", ["steps=300"])
    evolved, _ = bench.bench_population()
    batch, loop = Lockstep(spec), Lockstep(spec)
    loop._batched = False
    n = engine.BATCH_MIN + 8
    for eng in (batch, loop):
        for k, g in enumerate((evolved * 2)[:n]):
            eng.submit(k, g, seed=k % 3, trace=k % 4 == 0)
    da, db = batch.drain(n), loop.drain(n)
    assert batch._bt is not None and loop._bt is None
    assert sum(r.collided for r in da) >= 3
    assert all(_same(a, b) for a, b in zip(da, db, strict=True))


def test_batch_of_few_robots_equals_the_loop(monkeypatch):
    """The Batch path forced on batches below BATCH_MIN (1 and 5 robots): steps where every
    robot is outside the safe cells (no Batch call for the last substep) and a batch that
    empties one robot at a time."""
    from ens3_mj.evaluation import engine

    monkeypatch.setattr(engine, "BATCH_MIN", 1)
    spec = load_spec("obstacle", ["steps=400"])
    evolved, _ = bench.bench_population()
    for n in (1, 5):
        batch, loop = Lockstep(spec, slots=n), Lockstep(spec, slots=n)
        loop._batched = False
        ra, rb = batch.run(evolved[:10], 2, trace=True), loop.run(evolved[:10], 2, trace=True)
        assert batch._bt is not None and loop._bt is None
        assert any(r.collided for r in ra)  # robots go near the walls
        assert all(_same(a, b) for a, b in zip(ra, rb, strict=True))


def _light_population(spec, n: int) -> list[Genome]:
    """Evolved-looking networks with light and proximity synapses (tests/test_evaluator's)."""
    from test_evaluator import population

    return population(spec, n)


@pytest.mark.parametrize(("task", "overrides"), [
    ("light", ["steps=250"]),
    ("light_moving", ["steps=200", "robot.latency_steps=3"]),  # a lamp that moves, older inputs
    ("light_two", ["steps=200", "robot.ir_model=ksim"]),
])
def test_light_in_the_lagged_order_equals_the_split_order(task, overrides):
    """Light sensed in the lagged order (its F2 reward one step late, the lines of sight cast
    on one static MjData) through the Batch and through the loop, against the split order:
    the same results and traces, for a full batch on one seed and for mixed seeds fed
    incrementally with traces; and the IR casts were skipped on many steps (`RayCull`), not
    all: robots near a wall cast."""
    from ens3_mj.evaluation import engine

    spec = load_spec(task, overrides)
    pop = _light_population(spec, engine.BATCH_MIN + 4)
    batch, split = _pair(spec)
    loop = Lockstep(spec)
    loop._batched = False
    runs = [e.run(pop, 3) for e in (batch, loop, split)]
    assert batch._bt is not None and loop._bt is None
    assert all(_same(a, b) and _same(c, b) for a, c, b in zip(*runs, strict=True))
    for eng in (batch, loop, split):
        for k, g in enumerate(pop):
            eng.submit(k, g, seed=k % 3, trace=k % 5 == 0)
    da, dc, db = (e.drain(len(pop)) for e in (batch, loop, split))
    assert all(_same(a, b) and _same(c, b) for a, c, b in zip(da, dc, db, strict=True))
    steps = sum(r.steps for r in runs[0]) + sum(r.steps for r in da)  # robot-steps
    assert steps // 10 < batch.culled < steps  # both kinds of step were taken
    assert loop.culled == batch.culled and split.culled == 0

