"""Measuring behaviour and networks: the numbers behind the paper's claims, for any genome.

* `coverage`: share of the free 5 cm arena cells the robot's centre visited (section 3.1's
  "exploring nearly all of the accessible space").
* `turning_radius`: the radius of the path's curvature (section 4.2's "wide semi-circular path"
  versus "turn in its own central axis").
* `lamp_approach`: reach and stay statistics of a light seeker over many starts (Fig. 5).
* `ablate`: delete every synapse leaving an input group, as section 4.2 does by hand.
* `self_excitatory`: hidden neurons with a positive self-loop and their hysteresis interval
  (section 4.1).
* `light_profile`: what the light sensors (and F2's light term) read as a robot facing the
  lamp comes closer: where the brightest place is, so where a light seeker should stop.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from .arenas import ROBOT_RADIUS, clearance_many
from .config import TaskSpec
from .ens3.genome import Genome
from .ens3.network import bistable_interval
from .episode import Episode
from .evaluator import Rollout, RolloutResult, compile_model
from .sensors import scale_light

GROUP_PREFIX = {"proximity": "ir", "light": "ls"}


def free_cells(arena: dict, cell: float = 0.05) -> np.ndarray:
    """Centres (k, 2) of the grid cells where the robot's centre fits."""
    half = float(arena.get("size", 1.0)) / 2
    centres = np.arange(-half + cell / 2, half, cell)
    grid = np.array([(x, y) for x in centres for y in centres])
    return grid[clearance_many(arena, grid) > ROBOT_RADIUS]


def coverage(path_xy: np.ndarray, arena: dict, cell: float = 0.05) -> float:
    """Fraction of free cells (of side `cell` m) that the path's points fall into."""
    free = free_cells(arena, cell)
    half = float(arena.get("size", 1.0)) / 2
    index = lambda p: (np.floor((p + half) / cell)).astype(int)  # noqa: E731
    free_idx = {tuple(i) for i in index(free)}
    visited = {tuple(i) for i in index(np.asarray(path_xy)[:, :2])}
    return len(free_idx & visited) / max(len(free_idx), 1)


def turning_radius(pose: np.ndarray, window: int = 25) -> float:
    """Median radius (m) of the path: arc length / heading change over windows of steps.

    0 means turning on the spot; a straight line gives a large value (capped at 100 m).
    Windows in which the robot stands still (under 1 mm and 0.05 rad) say nothing about a
    curve and are left out; a path that never moves gives NaN.
    """
    pose = np.asarray(pose)
    xy, yaw = pose[:, :2], np.unwrap(pose[:, 2])
    radii = []
    for a in range(0, len(pose) - window, window):
        b = a + window
        arc = np.sum(np.linalg.norm(np.diff(xy[a:b + 1], axis=0), axis=1))
        turn = abs(yaw[b] - yaw[a])
        if arc < 1e-3 and turn < 0.05:
            continue
        radii.append(min(arc / turn, 100.0) if turn > 1e-9 else 100.0)
    return float(np.median(radii)) if radii else math.nan


def ablate(genome: Genome, group: str) -> Genome:
    """A copy of `genome` without the synapses leaving the inputs of `group`."""
    prefix = GROUP_PREFIX[group]
    g = genome.copy()
    sources = {i for i, lab in zip(g.input_ids, g.inputs, strict=True) if lab.startswith(prefix)}
    g.synapses = {k: w for k, w in g.synapses.items() if k[0] not in sources}
    return g


@dataclass
class Approach:
    seed: int
    reached: bool  # came within `radius` of a lamp
    first_lamp: int  # index of the lamp reached first (-1: none)
    front_lamp: int  # index of the lamp closest in front at the start (-1: none in front)
    min_distance: float
    mean_distance_second_half: float
    path: np.ndarray


def _lamp_distance(result: RolloutResult) -> np.ndarray:
    """(T+1, L) horizontal distances from the robot's centre to each lamp."""
    xy = result.trace["pose"][:, None, :2]
    return np.linalg.norm(result.trace["lamps"][:, :, :2] - xy, axis=2)


def front_lamp(pose: tuple[float, float, float], lamps: np.ndarray) -> int:
    """The closest lamp among those within +-90 degrees of the heading; -1 when none is."""
    x, y, yaw = pose
    d = np.hypot(lamps[:, 0] - x, lamps[:, 1] - y)
    bearing = np.arctan2(lamps[:, 1] - y, lamps[:, 0] - x) - yaw
    ahead = np.cos(bearing) > 0
    if not ahead.any():
        return -1
    return int(np.argmin(np.where(ahead, d, np.inf)))


def lamp_approach(genome: Genome, spec: TaskSpec, starts: int = 20, seed: int = 0,
                  radius: float = 0.10) -> list[Approach]:
    """Run `genome` from `starts` random starts and measure how it approaches the lamps."""
    seeds = [seed + k for k in range(starts)]
    out = []
    for s, r in zip(seeds, Rollout(spec).run_starts(genome, seeds, trace=True), strict=True):
        dist = _lamp_distance(r)
        nearest = dist.min(axis=1)
        hit = np.flatnonzero(nearest < radius)
        first = int(np.argmin(dist[hit[0]])) if len(hit) else -1
        half = len(nearest) // 2
        out.append(Approach(s, bool(len(hit)), first,
                            front_lamp(tuple(r.trace["pose"][0]), r.trace["lamps"][0]),
                            float(nearest.min()), float(nearest[half:].mean()),
                            r.trace["pose"]))
    return out


def without_lamps(spec: TaskSpec) -> TaskSpec:
    """The same task in the dark."""
    arena = {**spec.arena, "lamps": [], "lamp_motion": None, "min_lamp_distance": 0.0}
    return dataclasses.replace(spec, arena=arena)


@dataclass
class SelfExcitation:
    neuron: int
    self_weight: float
    bias: float
    bistable: tuple[float, float] | None  # input interval with two stable states


def self_excitatory(genome: Genome) -> list[SelfExcitation]:
    """Hidden (and output) neurons with a positive self-connection and their hysteresis."""
    out = []
    for n in genome.noninput_ids:
        w = genome.synapses.get((n, n))
        if w is not None and w > 0:
            b = genome.bias.get(n, 0.0)
            out.append(SelfExcitation(n, w, b, bistable_interval(w, b)))
    return out


def light_profile(spec: TaskSpec, distances: np.ndarray) -> np.ndarray:
    """F2's light term 1 - P_ls (noise-free) of a robot facing the first lamp with its centre
    `distances` (m) away. With the light model of issue 11 it rises monotonically up to the
    bulb (about 40 mm, where the robot's rim meets a 40 mm high bulb); closer, the lamp would
    be over the robot's body, behind every sensor."""
    model = compile_model(spec)
    data = mujoco.MjData(model)
    ep = Episode(spec, model, noise=False)
    x, y = spec.arena["lamps"][0]["pos"]
    out = []
    for r in np.asarray(distances, dtype=float):
        ep.place(data, x - r, y, 0.0)  # facing +x, towards the lamp
        out.append(float(scale_light(ep.light).max()))  # = 1 - P_ls of the brightest sensor
    return np.array(out)
