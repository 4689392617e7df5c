"""The evaluation package's seams: every evaluator kind satisfies one `Evaluator` protocol, and
the engine's collision flags come from Episode's public `obstacle_flags` (walls and obstacles,
never the floor or robot)."""

from __future__ import annotations

import mujoco

import ens3_mj.evaluation as evaluation
from ens3_mj.config import load_spec
from ens3_mj.evaluation import (
    Evaluator,
    LocalEvaluator,
    Lockstep,
    PoolEvaluator,
    RayEvaluator,
    make_evaluator,
)


def test_every_evaluator_kind_satisfies_the_protocol():
    for cls in (LocalEvaluator, PoolEvaluator, RayEvaluator):
        assert issubclass(cls, Evaluator), cls
    spec = load_spec("obstacle", ["steps=5"])
    local = make_evaluator(spec, workers=1)
    pool = make_evaluator(spec, workers=2)  # no process starts before the first run
    try:
        assert isinstance(local, LocalEvaluator) and isinstance(local, Evaluator)
        assert isinstance(pool, PoolEvaluator) and isinstance(pool, Evaluator)
    finally:
        local.close()
        pool.close()


def test_engine_takes_collision_flags_from_episode():
    spec = load_spec("obstacle", ["steps=5"])
    engine = Lockstep(spec, slots=1)
    m, flags = engine.model, engine.episode.obstacle_flags
    assert len(flags) == m.ngeom
    named = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "": flags[g]
             for g in range(m.ngeom)}
    walls = [n for n in named if n.endswith(("wall_north", "wall_south", "wall_east",
                                             "wall_west"))]
    assert len(walls) == 4 and all(named[n] for n in walls)
    obstacles = [n for n in named if "obstacle" in n]
    assert obstacles and all(named[n] for n in obstacles)
    assert sum(flags) == len(walls) + len(obstacles)  # nothing else counts as a collision


def test_engine_takes_obstacle_ids_from_the_arena_entity():
    """compile_task_model gives the walls' and obstacles' ids as the arena entity binds them;
    they are the geoms the engine's episode counts as a collision, and the same the names
    of the layout would find."""
    from ens3_mj.episode import Episode
    from ens3_mj.evaluation.engine import compile_task_model

    for task in ("obstacle", "light", "obstacle_cluttered"):
        spec = load_spec(task, ["steps=5"])
        model, ids = compile_task_model(spec)
        assert len(ids) == len(spec.layout.obstacle_geom_names) and 0 not in ids  # 0: floor
        flags = Lockstep(spec, slots=1).episode.obstacle_flags
        assert [g for g, f in enumerate(flags) if f] == sorted(ids), task
        assert flags == Episode(spec, model).obstacle_flags  # found by name: the same


def test_evaluate_returns_typed_results_the_algorithm_loop_uses():
    """evaluate() gives one EvalResult per genome (the rollout's task fitness, steps and
    collision); tell() takes them and selects exactly as from the bare numbers."""
    from ens3_mj.config import compose, to_dict
    from ens3_mj.ens3.algorithm import ENS3
    from ens3_mj.evaluation import EvalResult
    from ens3_mj.evolve import OUTPUTS, ens3_config

    cfg = to_dict(compose("obstacle", ["population=8", "steps=120", "seed=3"]))
    spec = load_spec("obstacle", ["steps=120"])
    ev = LocalEvaluator(spec)
    typed = ENS3(ens3_config(cfg), spec.input_labels, OUTPUTS, seed=3)
    plain = ENS3(ens3_config(cfg), spec.input_labels, OUTPUTS, seed=3)
    for _ in range(3):
        seed, genomes = typed.ask()
        assert plain.ask()[1] == genomes
        results = ev.evaluate(genomes, seed)
        rollouts = ev.run(genomes, seed)
        assert all(isinstance(r, EvalResult) for r in results)
        assert [(r.fitness, r.steps, r.collided, r.failed) for r in results] == [
            (x.fitness, x.steps, x.collided, x.failed) for x in rollouts]
        a, b = typed.tell(results), plain.tell([r.fitness for r in results])
        assert a.fitness == b.fitness and a.best_index == b.best_index
        assert a.steps == [r.steps for r in results] and b.steps == []
        assert a.collisions == sum(r.collided for r in results)
    assert typed.state_dict() == plain.state_dict()


def test_spec_to_config_round_trips():
    """What the pool and Ray workers receive reads back to the very same spec, for every
    task and with overrides (a robot key, a fitness term) that a field-by-field copy could
    drop."""
    from ens3_mj.config import TaskSpec

    for task, overrides in (("light", []), ("obstacle", ["robot.noise.motor=0.0"]),
                            ("obstacle_cluttered", ["steps=77", "terminate_on_collision=true"])):
        spec = load_spec(task, overrides)
        back = TaskSpec.from_config(spec.to_config())
        assert back == spec, task
        assert evaluation.spec_to_config(spec) == spec.to_config()
