"""Arenas: a walled square with obstacles and lamps, built from an `ArenaLayout` (ens3_mj.layout).

Geom groups: 0 = arena geoms the IR and light rays see (floor, walls, obstacles), 1 = lamp bulbs
(visual only: they neither collide nor block rays). Lamps are bodies named `lamp<i>` holding a
bulb geom and a MuJoCo <light>; a moving lamp is a mocap body.

The arena exposes its parts as dm_control's `Floor` exposes `ground_geoms`: `ground_geoms`,
`wall_geoms`, `obstacle_geoms` (walls and obstacles: what a contact with counts as a collision)
and `lamp_bodies`; a task finds them in the compiled model through `physics.bind`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from dm_control import composer, mjcf

from .layout import ArenaLayout, Box, Cylinder, as_layout
from .paths import model_path
from .robot import dimensions


class KheperaArena(composer.Arena):
    """The walled square arena of the paper's experiments."""

    def _build(self, layout: ArenaLayout | Mapping[str, Any],  # type: ignore[override]
               name: str = "arena") -> None:
        super()._build(name=name, xml_path=str(model_path("arena.xml")))
        self.layout = lay = as_layout(layout)
        h = lay.wall_height
        wb = self.mjcf_model.worldbody
        self._ground_geoms = (wb.add("geom", name="floor", type="plane",
                                     size=[lay.size, lay.size, 0.05], material="floor", group=0),)
        self._wall_geoms = tuple(wb.add("geom", name=w.name, type="box", pos=list(w.pos),
                                        size=list(w.half_size), material="wall", group=0)
                                 for w in lay.walls)
        obstacles = []
        for ob in lay.obstacles:
            x, y = ob.pos
            if isinstance(ob, Box):
                hx, hy = ob.half_size
                obstacles.append(wb.add("geom", name=ob.name, type="box", pos=[x, y, h / 2],
                                        size=[hx, hy, h / 2], euler=[0, 0, ob.yaw],
                                        material="obstacle", group=0))
            elif isinstance(ob, Cylinder):
                obstacles.append(wb.add("geom", name=ob.name, type="cylinder", pos=[x, y, h / 2],
                                        size=[ob.radius, h / 2], material="obstacle", group=0))
        self._obstacle_geoms = self._wall_geoms + tuple(obstacles)
        lamps = []
        for i, lamp in enumerate(lay.lamps):
            x, y = lamp.pos
            body = wb.add("body", name=lamp.name, pos=[x, y, lamp.height],
                          mocap=lay.moving_lamp and i == 0)
            body.add("geom", name=lamp.bulb, type="sphere", size=[0.012], material="bulb",
                     contype=0, conaffinity=0, group=1)
            body.add("light", name=lamp.name, pos=[0, 0, 0], dir=[0, 0, -1],
                     diffuse=[0.9, 0.85, 0.5], attenuation=[1, 0, 8], cutoff=90, castshadow=False)
            lamps.append(body)
        self._lamp_bodies = tuple(lamps)

    @property
    def ground_geoms(self) -> tuple[mjcf.Element, ...]:
        """The floor."""
        return self._ground_geoms

    @property
    def wall_geoms(self) -> tuple[mjcf.Element, ...]:
        return self._wall_geoms

    @property
    def obstacle_geoms(self) -> tuple[mjcf.Element, ...]:
        """Walls and obstacles, in the layout's order: a contact with one is a collision."""
        return self._obstacle_geoms

    @property
    def lamp_bodies(self) -> tuple[mjcf.Element, ...]:
        """One body per lamp (lamp 0 a mocap body when it moves)."""
        return self._lamp_bodies

    @property
    def obstacle_names(self) -> list[str]:
        return [g.name for g in self._obstacle_geoms]

    @property
    def lamp_names(self) -> list[str]:
        return [b.name for b in self._lamp_bodies]


def lamp_position(arena: ArenaLayout | Mapping[str, Any], index: int, t: float) -> np.ndarray:
    """Lamp `index` at time `t` s: fixed, or lamp 0 circling the centre when `lamp_motion`."""
    return as_layout(arena).lamp_position(index, t)


def clearance_many(arena: ArenaLayout | Mapping[str, Any], xy: np.ndarray) -> np.ndarray:
    """Free distance (m) from each point of `xy` (n, 2) to the nearest wall or obstacle surface."""
    return as_layout(arena).clearance_many(xy)


def clearance(arena: ArenaLayout | Mapping[str, Any], x: float, y: float) -> float:
    """Free distance (m) from the point (x, y) to the nearest wall or obstacle surface."""
    return as_layout(arena).clearance(x, y)


def sample_start_pose(arena: ArenaLayout | Mapping[str, Any], rng: np.random.Generator,
                      margin: float = 0.03) -> tuple[float, float, float]:
    """A collision-free start (x, y, yaw) drawn uniformly; `margin` m of free space around."""
    lay = as_layout(arena)
    half = lay.half
    radius = dimensions().body_radius
    lamps = [lay.lamp_position(i, 0.0) for i in range(len(lay.lamps))]
    for _ in range(10000):
        x, y = rng.uniform(-half, half, size=2)
        yaw = rng.uniform(-math.pi, math.pi)
        if lay.clearance(x, y) < radius + margin:
            continue
        if any(math.hypot(x - p[0], y - p[1]) < lay.min_lamp_distance for p in lamps):
            continue
        return float(x), float(y), float(yaw)
    raise ValueError("no collision-free start pose found: the arena is too crowded")
