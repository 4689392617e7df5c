"""Arenas: a walled square with obstacles and lamps, built from the task config's `arena` block.

Geom groups: 0 = arena geoms the IR and light rays see (floor, walls, obstacles), 1 = lamp bulbs
(visual only: they neither collide nor block rays). Lamps are bodies named `lamp<i>` holding a
bulb geom and a MuJoCo <light>; a moving lamp is a mocap body.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from dm_control import composer

from .paths import model_path

ROBOT_RADIUS = 0.0275  # m


class KheperaArena(composer.Arena):
    """The walled square arena of the paper's experiments."""

    def _build(self, spec: dict[str, Any], name: str = "arena") -> None:  # type: ignore[override]
        super()._build(name=name, xml_path=str(model_path("arena.xml")))
        self.spec = spec
        size = float(spec.get("size", 1.0))
        h = float(spec.get("wall_height", 0.05))
        t = float(spec.get("wall_thickness", 0.02))
        wb = self.mjcf_model.worldbody
        wb.add("geom", name="floor", type="plane", size=[size, size, 0.05], material="floor",
               group=0)
        half = size / 2
        for wname, pos, hs in (
            ("wall_north", [0, half + t / 2, h / 2], [half + t, t / 2, h / 2]),
            ("wall_south", [0, -half - t / 2, h / 2], [half + t, t / 2, h / 2]),
            ("wall_east", [half + t / 2, 0, h / 2], [t / 2, half, h / 2]),
            ("wall_west", [-half - t / 2, 0, h / 2], [t / 2, half, h / 2]),
        ):
            wb.add("geom", name=wname, type="box", pos=pos, size=hs, material="wall", group=0)
        self.obstacle_names = [g for g in ("wall_north", "wall_south", "wall_east", "wall_west")]
        for i, ob in enumerate(spec.get("obstacles") or []):
            gname = f"obstacle{i}"
            x, y = ob["pos"]
            if ob["shape"] == "box":
                hx, hy = ob["size"]
                wb.add("geom", name=gname, type="box", pos=[x, y, h / 2], size=[hx, hy, h / 2],
                       euler=[0, 0, float(ob.get("yaw", 0.0))], material="obstacle", group=0)
            elif ob["shape"] == "cylinder":
                wb.add("geom", name=gname, type="cylinder", pos=[x, y, h / 2],
                       size=[ob["radius"], h / 2], material="obstacle", group=0)
            else:
                raise ValueError(f"obstacle {i}: shape {ob['shape']!r} is not box or cylinder")
            self.obstacle_names.append(gname)
        self.lamp_names = []
        moving = spec.get("lamp_motion") is not None
        for i, lamp in enumerate(spec.get("lamps") or []):
            x, y = lamp["pos"]
            z = float(lamp.get("height", 0.04))
            body = wb.add("body", name=f"lamp{i}", pos=[x, y, z], mocap=moving and i == 0)
            body.add("geom", name=f"bulb{i}", type="sphere", size=[0.012], material="bulb",
                     contype=0, conaffinity=0, group=1)
            body.add("light", name=f"lamp{i}", pos=[0, 0, 0], dir=[0, 0, -1],
                     diffuse=[0.9, 0.85, 0.5], attenuation=[1, 0, 8], cutoff=90, castshadow=False)
            self.lamp_names.append(f"lamp{i}")


def lamp_position(spec: dict[str, Any], index: int, t: float) -> np.ndarray:
    """Lamp `index` at time `t` s: fixed, or lamp 0 circling the centre when `lamp_motion`."""
    lamp = spec["lamps"][index]
    z = float(lamp.get("height", 0.04))
    motion = spec.get("lamp_motion")
    if motion is not None and index == 0:
        x0, y0 = lamp["pos"]
        r = float(motion["radius"])
        phase0 = math.atan2(y0, x0)
        w = 2 * math.pi / float(motion["period"])
        return np.array([r * math.cos(phase0 + w * t), r * math.sin(phase0 + w * t), z])
    return np.array([lamp["pos"][0], lamp["pos"][1], z])


def clearance_many(spec: dict[str, Any], xy: np.ndarray) -> np.ndarray:
    """Free distance (m) from each point of `xy` (n, 2) to the nearest wall or obstacle surface."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    x, y = xy[:, 0], xy[:, 1]
    half = float(spec.get("size", 1.0)) / 2
    best = np.minimum(half - np.abs(x), half - np.abs(y))
    for ob in spec.get("obstacles") or []:
        ox, oy = ob["pos"]
        if ob["shape"] == "cylinder":
            d = np.hypot(x - ox, y - oy) - float(ob["radius"])
        else:
            yaw = math.radians(float(ob.get("yaw", 0.0)))
            c, s = math.cos(yaw), math.sin(yaw)
            lx = c * (x - ox) + s * (y - oy)
            ly = -s * (x - ox) + c * (y - oy)
            hx, hy = ob["size"]
            qx, qy = np.abs(lx) - hx, np.abs(ly) - hy
            d = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(
                np.maximum(qx, qy), 0.0)
        best = np.minimum(best, d)
    return best


def clearance(spec: dict[str, Any], x: float, y: float) -> float:
    """Free distance (m) from the point (x, y) to the nearest wall or obstacle surface."""
    return float(clearance_many(spec, np.array([[x, y]]))[0])


def sample_start_pose(spec: dict[str, Any], rng: np.random.Generator,
                      margin: float = 0.03) -> tuple[float, float, float]:
    """A collision-free start (x, y, yaw) drawn uniformly; `margin` m of free space around."""
    half = float(spec.get("size", 1.0)) / 2
    min_lamp = float(spec.get("min_lamp_distance", 0.0))
    lamps = [lamp_position(spec, i, 0.0) for i in range(len(spec.get("lamps") or []))]
    for _ in range(10000):
        x, y = rng.uniform(-half, half, size=2)
        yaw = rng.uniform(-math.pi, math.pi)
        if clearance(spec, x, y) < ROBOT_RADIUS + margin:
            continue
        if any(math.hypot(x - p[0], y - p[1]) < min_lamp for p in lamps):
            continue
        return float(x), float(y), float(yaw)
    raise ValueError("no collision-free start pose found: the arena is too crowded")
