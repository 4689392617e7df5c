"""The evaluation package's seams: every evaluator kind satisfies one `Evaluator` protocol, the
old `ens3_mj.evaluator` imports name the very same objects, and the engine's collision flags
come from Episode's public `obstacle_flags` (walls and obstacles, never the floor or robot)."""

from __future__ import annotations

import mujoco

import ens3_mj.evaluation as evaluation
import ens3_mj.evaluator as old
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


def test_old_module_reexports_the_package():
    for name in old.__all__:
        assert getattr(old, name) is getattr(evaluation, name), name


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
