"""The arena described once (ens3_mj.layout): the compiled MJCF, the episode's collision geoms,
clearance and the drawn outlines all agree with the one typed layout."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from dm_control import mjcf

from ens3_mj.arenas import KheperaArena
from ens3_mj.config import load_spec
from ens3_mj.layout import ArenaLayout, Box, Cylinder
from ens3_mj.tasks import make_task

TASKS = ["obstacle", "obstacle_cluttered", "light", "light_moving", "light_two"]


def _compiled(task: str):
    spec = load_spec(task)
    t = make_task(spec)
    physics = mjcf.Physics.from_mjcf_model(t.root_entity.mjcf_model)
    return spec, t, physics


@pytest.mark.parametrize("task", TASKS)
def test_compiled_arena_is_the_layout(task):
    spec, t, physics = _compiled(task)
    lay = spec.layout
    m = physics.model
    arena = t.root_entity
    assert isinstance(arena, KheperaArena) and arena.layout == lay
    for wall, geom in zip(lay.walls, arena.wall_geoms, strict=True):
        g = m.geom(wall.name)
        np.testing.assert_allclose(g.pos, wall.pos, atol=1e-15)
        np.testing.assert_allclose(g.size, wall.half_size, atol=1e-15)
        assert physics.bind(geom).element_id == g.id
    obstacles = arena.obstacle_geoms[len(lay.walls):]
    assert len(obstacles) == len(lay.obstacles)
    for ob, geom in zip(lay.obstacles, obstacles, strict=True):
        g = m.geom(ob.name)
        assert physics.bind(geom).element_id == g.id
        np.testing.assert_allclose(g.pos[:2], ob.pos, atol=1e-15)
        assert g.pos[2] == pytest.approx(lay.wall_height / 2)
        if isinstance(ob, Box):
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
            np.testing.assert_allclose(g.size[:2], ob.half_size, atol=1e-15)
            yaw = 2 * math.degrees(math.atan2(g.quat[3], g.quat[0]))
            assert yaw == pytest.approx(ob.yaw, abs=1e-9)
        else:
            assert isinstance(ob, Cylinder) and g.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
            assert g.size[0] == ob.radius
    assert [b.name for b in arena.lamp_bodies] == [lamp.name for lamp in lay.lamps]
    for i, (lamp, body) in enumerate(zip(lay.lamps, arena.lamp_bodies, strict=True)):
        b = m.body(lamp.name)
        assert body.full_identifier == lamp.name  # (bind refuses mocap bodies)
        np.testing.assert_allclose(b.pos, lay.lamp_position(i, 0.0), atol=1e-15)
        assert (b.mocapid[0] >= 0) == (lay.moving_lamp and i == 0)
    assert physics.bind(arena.ground_geoms).element_id.tolist() == [m.geom("floor").id]


@pytest.mark.parametrize("task", ["obstacle", "light"])
def test_episode_collides_with_the_arena_obstacle_geoms(task):
    """The task's episode takes its collision geoms from the arena entity (physics.bind); an
    episode on a bare model finds the same ones by the layout's names."""
    from ens3_mj.episode import Episode

    spec, t, physics = _compiled(task)
    t.after_compile(physics, np.random.RandomState(0))
    bound = set(physics.bind(t.root_entity.obstacle_geoms).element_id.tolist())
    flags = t.episode.obstacle_flags
    assert {g for g, f in enumerate(flags) if f} == bound
    assert Episode(spec, physics.model.ptr).obstacle_flags == flags
    floor = int(physics.bind(t.root_entity.ground_geoms).element_id[0])
    assert not flags[floor]


def test_clearance_is_zero_on_every_outline_and_positive_inside_the_free_area():
    lay = load_spec("obstacle_cluttered").layout
    walls, obstacles = lay.outlines()
    for strip in obstacles:  # on an obstacle's surface: nothing is farther than it
        assert lay.clearance_many(strip).max() <= 1e-12
    for ob, strip in zip(lay.obstacles, obstacles, strict=True):
        np.testing.assert_allclose(ob.distance(strip[:, 0], strip[:, 1]), 0.0, atol=1e-12)
    np.testing.assert_allclose(lay.clearance_many(walls[0][:-1]), 0.0, atol=1e-12)
    (x0, x1), (y0, y1) = lay.bounds
    assert (x0, x1, y0, y1) == (-lay.half, lay.half, -lay.half, lay.half)
    assert walls[1].max() == pytest.approx(lay.half + lay.wall_thickness)
    # a point mid-way between the walls and an obstacle-free corner: its distance to the walls
    assert lay.clearance(x1 - 0.01, 0.0) == pytest.approx(0.01)


def test_layout_reads_every_key_of_the_arena_block_and_its_defaults():
    lay = ArenaLayout.from_config({"obstacles": [{"shape": "cylinder", "pos": [0, 1],
                                                  "radius": 1}],
                                   "lamps": [{"pos": [0.1, 0.2]}]})
    assert (lay.size, lay.wall_height, lay.wall_thickness) == (1.0, 0.05, 0.02)
    assert lay.obstacles == (Cylinder("obstacle0", (0.0, 1.0), 1.0),)
    assert lay.lamps[0].height == 0.04 and lay.lamps[0].bulb == "bulb0"
    assert lay.lamp_motion is None and not lay.moving_lamp
    spec = load_spec("light_moving")
    assert spec.layout.lamp_motion.radius == spec.arena["lamp_motion"]["radius"]
    assert spec.layout.min_lamp_distance == spec.arena.get("min_lamp_distance", 0.0)
    with pytest.raises(ValueError, match="not box or cylinder"):
        ArenaLayout.from_config({"obstacles": [{"shape": "cone", "pos": [0, 0]}]})
