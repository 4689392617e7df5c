"""The arena described once, typed: walls, obstacles, lamps and the free area, in metres.

`ArenaLayout.from_config` reads a task config's `arena` block (the only code that does), and
everything that needs the arena's geometry takes it from here: the MJCF builder
(`ens3_mj.arenas.KheperaArena`), clearance and start poses, the Rerun recording's outlines
and the figures. So a wall or an obstacle cannot be drawn where it is not simulated.

Names: walls `wall_north|south|east|west`, obstacles `obstacle<i>`, lamps `lamp<i>` (body and
light) with bulb `bulb<i>`; they are the MJCF names, and the episode finds the geoms by them.
Pure numpy: no dm_control or Rerun here, so config validation and figures stay light.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Union

import numpy as np

#: Defaults of the optional `arena.*` keys (a saved run's config may lack them).
DEFAULT_SIZE = 1.0  # m, inner side of the walled square
DEFAULT_WALL_HEIGHT = 0.05  # m
DEFAULT_WALL_THICKNESS = 0.02  # m
DEFAULT_LAMP_HEIGHT = 0.04  # m, bulb centre above the floor


def circle(cx: float, cy: float, r: float, n: int = 48) -> np.ndarray:
    """A closed circle (n + 1, 2) of radius `r` around (cx, cy), as drawings outline one."""
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return np.column_stack([cx + r * np.cos(a), cy + r * np.sin(a)])


def _square(half: float) -> np.ndarray:
    return np.array([[-half, -half], [half, -half], [half, half], [-half, half], [-half, -half]])


@dataclass(frozen=True)
class Wall:
    """One wall: a box with centre `pos` (x, y, z) and half-sizes `half_size` (m)."""

    name: str
    pos: tuple[float, float, float]
    half_size: tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    """A box obstacle: centre (x, y), half-sizes (hx, hy) m, turned `yaw` degrees about z."""

    name: str
    pos: tuple[float, float]
    half_size: tuple[float, float]
    yaw: float = 0.0

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed distance (m) from points to the box's outline (negative inside)."""
        ox, oy = self.pos
        yaw = math.radians(self.yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        lx = c * (x - ox) + s * (y - oy)
        ly = -s * (x - ox) + c * (y - oy)
        hx, hy = self.half_size
        qx, qy = np.abs(lx) - hx, np.abs(ly) - hy
        return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(
            np.maximum(qx, qy), 0.0)

    def outline(self) -> np.ndarray:
        """The closed outline (5, 2) seen from above."""
        x, y = self.pos
        hx, hy = self.half_size
        c, s = math.cos(math.radians(self.yaw)), math.sin(math.radians(self.yaw))
        corners = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
        return corners @ np.array([[c, s], [-s, c]]) + [x, y]


@dataclass(frozen=True)
class Cylinder:
    """A cylinder obstacle: centre (x, y) and radius (m)."""

    name: str
    pos: tuple[float, float]
    radius: float

    def distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Signed distance (m) from points to the cylinder's surface (negative inside)."""
        return np.hypot(x - self.pos[0], y - self.pos[1]) - self.radius

    def outline(self) -> np.ndarray:
        """The closed outline (49, 2) seen from above."""
        return circle(self.pos[0], self.pos[1], self.radius)


Obstacle = Union[Box, Cylinder]  # noqa: UP007 - a runtime alias


@dataclass(frozen=True)
class Lamp:
    """A lamp: the bulb centre at (x, y) and `height` m above the floor (visual only)."""

    name: str
    bulb: str
    pos: tuple[float, float]
    height: float


@dataclass(frozen=True)
class LampMotion:
    """Lamp 0 circles the arena's centre at `radius` m once every `period` s."""

    radius: float
    period: float


@dataclass(frozen=True)
class ArenaLayout:
    """A walled square (inner side `size`) with obstacles and lamps."""

    size: float = DEFAULT_SIZE
    wall_height: float = DEFAULT_WALL_HEIGHT
    wall_thickness: float = DEFAULT_WALL_THICKNESS
    obstacles: tuple[Obstacle, ...] = ()
    lamps: tuple[Lamp, ...] = ()
    lamp_motion: LampMotion | None = None
    min_lamp_distance: float = 0.0  # m: start poses at least this far from every lamp

    @classmethod
    def from_config(cls, arena: Mapping[str, Any]) -> ArenaLayout:
        """The layout of a config's `arena` block (validated by ens3_mj.config's schema)."""
        obstacles: list[Obstacle] = []
        for i, ob in enumerate(arena.get("obstacles") or []):
            x, y = ob["pos"]
            if ob["shape"] == "box":
                hx, hy = ob["size"]
                obstacles.append(Box(f"obstacle{i}", (float(x), float(y)),
                                     (float(hx), float(hy)), float(ob.get("yaw", 0.0))))
            elif ob["shape"] == "cylinder":
                obstacles.append(Cylinder(f"obstacle{i}", (float(x), float(y)),
                                          float(ob["radius"])))
            else:
                raise ValueError(f"obstacle {i}: shape {ob['shape']!r} is not box or cylinder")
        lamps = tuple(Lamp(f"lamp{i}", f"bulb{i}", (float(lamp["pos"][0]), float(lamp["pos"][1])),
                           float(lamp.get("height", DEFAULT_LAMP_HEIGHT)))
                      for i, lamp in enumerate(arena.get("lamps") or []))
        motion = arena.get("lamp_motion")
        return cls(size=float(arena.get("size", DEFAULT_SIZE)),
                   wall_height=float(arena.get("wall_height", DEFAULT_WALL_HEIGHT)),
                   wall_thickness=float(arena.get("wall_thickness", DEFAULT_WALL_THICKNESS)),
                   obstacles=tuple(obstacles), lamps=lamps,
                   lamp_motion=None if motion is None else LampMotion(
                       float(motion["radius"]), float(motion["period"])),
                   min_lamp_distance=float(arena.get("min_lamp_distance", 0.0)))

    # -- geometry -------------------------------------------------------------------------
    @property
    def half(self) -> float:
        """Half the inner side (m): the free area is [-half, half] x [-half, half]."""
        return self.size / 2

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The free area inside the walls, ((x_min, x_max), (y_min, y_max)) m."""
        return (-self.half, self.half), (-self.half, self.half)

    @property
    def outer_half(self) -> float:
        """Half the outer side (m), walls included."""
        return self.half + self.wall_thickness

    @property
    def walls(self) -> tuple[Wall, ...]:
        """The four walls around the free area (north and south span the corners)."""
        half, t, h = self.half, self.wall_thickness, self.wall_height
        return (Wall("wall_north", (0, half + t / 2, h / 2), (half + t, t / 2, h / 2)),
                Wall("wall_south", (0, -half - t / 2, h / 2), (half + t, t / 2, h / 2)),
                Wall("wall_east", (half + t / 2, 0, h / 2), (t / 2, half, h / 2)),
                Wall("wall_west", (-half - t / 2, 0, h / 2), (t / 2, half, h / 2)))

    @property
    def obstacle_geom_names(self) -> list[str]:
        """The geoms a contact with which is a collision: the walls, then the obstacles."""
        return [w.name for w in self.walls] + [ob.name for ob in self.obstacles]

    @property
    def moving_lamp(self) -> bool:
        """Whether lamp 0 moves (then its body is a mocap body)."""
        return self.lamp_motion is not None and bool(self.lamps)

    def lamp_position(self, index: int, t: float) -> np.ndarray:
        """Lamp `index` at time `t` s: fixed, or lamp 0 circling the centre when it moves."""
        lamp = self.lamps[index]
        z = lamp.height
        motion = self.lamp_motion
        if motion is not None and index == 0:
            x0, y0 = lamp.pos
            r = motion.radius
            phase0 = math.atan2(y0, x0)
            w = 2 * math.pi / motion.period
            return np.array([r * math.cos(phase0 + w * t), r * math.sin(phase0 + w * t), z])
        return np.array([lamp.pos[0], lamp.pos[1], z])

    def clearance_many(self, xy: np.ndarray) -> np.ndarray:
        """Free distance (m) from each point of `xy` (n, 2) to the nearest wall or obstacle."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        x, y = xy[:, 0], xy[:, 1]
        half = self.half
        best = np.minimum(half - np.abs(x), half - np.abs(y))
        for ob in self.obstacles:
            best = np.minimum(best, ob.distance(x, y))
        return best

    def clearance(self, x: float, y: float) -> float:
        """Free distance (m) from the point (x, y) to the nearest wall or obstacle surface."""
        return float(self.clearance_many(np.array([[x, y]]))[0])

    def outlines(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """(wall strips, obstacle strips) seen from above, in world metres: the walls as the
        inner and the outer square, each obstacle as its closed outline."""
        return ([_square(self.half), _square(self.outer_half)],
                [ob.outline() for ob in self.obstacles])


def as_layout(arena: ArenaLayout | Mapping[str, Any]) -> ArenaLayout:
    """`arena` as a layout: a layout itself, or one read from a config's `arena` mapping."""
    return arena if isinstance(arena, ArenaLayout) else ArenaLayout.from_config(arena)
