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
  lamp comes closer: where the brightest place is, so where a light seeker should stop;
  `circling_optimum`: the circling radius around the lamp at which F2 pays the most per step.
* `exploration`: claim 1 from many fresh starts: F1, collisions and coverage at two horizons
  (5000 and 20000 steps), mean distance to the nearest wall, share of steps driving backwards;
  `ideal_sweep`: the coverage curve of a near-ideal sweep of the free cells with the true map
  (the ceiling); `reference` / `nearest_reference`: the hand-built explorer and wall follower
  (ens3_mj/references/) and which of them a genome resembles.
* `bistable_elements`: every positive feedback loop (self-loop w > 1, two-neuron loop, ... ,
  outputs included) with loop gain > 1, so with two stable states; `element_history`: how many
  the best of every generation and the population hold and how long each persists;
  `drive_through`: whether a rollout pushes an element's net input across both switching
  thresholds of its hysteresis interval.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from .config import TaskSpec
from .ens3.genome import Genome
from .ens3.network import Network, bistable_interval
from .episode import Episode
from .evaluation import Rollout, RolloutResult, compile_model, network_inputs
from .layout import ArenaLayout, as_layout
from .robot import PULSES_PER_M, SPEED_PERIOD, dimensions
from .rundir import RunDir
from .sensors import scale_light

if TYPE_CHECKING:
    from .transfer.check import CheckResult

#: Rim speed of one Khepera speed unit (1 pulse of 1/12 mm per 10 ms), m/s.
SPEED_UNIT = 1.0 / PULSES_PER_M / SPEED_PERIOD
REFERENCES = Path(__file__).resolve().parent / "references"

GROUP_PREFIX = {"proximity": "ir", "light": "ls"}


def free_cells(arena: ArenaLayout | dict, cell: float = 0.05) -> np.ndarray:
    """Centres (k, 2) of the grid cells where the robot's centre fits."""
    lay = as_layout(arena)
    half = lay.half
    centres = np.arange(-half + cell / 2, half, cell)
    grid = np.array([(x, y) for x in centres for y in centres])
    return grid[lay.clearance_many(grid) > dimensions().body_radius]


def coverage(path_xy: np.ndarray, arena: ArenaLayout | dict, cell: float = 0.05) -> float:
    """Fraction of free cells (of side `cell` m) that the path's points fall into."""
    free = free_cells(arena, cell)
    half = as_layout(arena).half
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
    backwards: float = math.nan  # share of steps driving backwards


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
                            r.trace["pose"], backwards_share(r.trace["motors"])))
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


def light_profile(spec: TaskSpec, distances: np.ndarray, bearing: float = 0.0) -> np.ndarray:
    """F2's light term 1 - P_ls (noise-free) of a robot with its centre `distances` (m) from the
    first lamp, the lamp `bearing` rad from its heading (0: facing it). With the light model of
    issue 11 it rises monotonically up to the bulb (about 40 mm, where the robot's rim meets a
    40 mm high bulb); closer, the lamp would be over the robot's body, behind every sensor."""
    model = compile_model(spec)
    data = mujoco.MjData(model)
    ep = Episode(spec, model, noise=False)
    x, y = spec.layout.lamps[0].pos
    out = []
    for r in np.asarray(distances, dtype=float):
        # heading 0 (+x); the lamp at angle `bearing` from the robot
        ep.place(data, x - r * math.cos(bearing), y - r * math.sin(bearing), 0.0)
        out.append(float(scale_light(ep.light).max()))  # = 1 - P_ls of the brightest sensor
    return np.array(out)


def circling_optimum(spec: TaskSpec, radii: np.ndarray) -> tuple[float, np.ndarray]:
    """The radius (m) of a circle around the lamp at which F2 pays the most per step, and F2
    per step on each of `radii`. On a circle of radius r at full speed the outer wheel turns at
    1 and the inner at (r - a/2) / (r + a/2) (a = axle), the lamp 90 degrees to the side: so
    alpha * M + beta * (1 - dM) + gamma * light_profile(r, 90 deg), the better side taken."""
    radii = np.asarray(radii, dtype=float)
    alpha, beta, gamma = (spec.fitness.get(k, 0.0) for k in ("alpha", "beta", "gamma"))
    axle = dimensions().axle
    inner = np.clip((radii - axle / 2) / (radii + axle / 2), -1.0, 1.0)
    light = np.maximum(light_profile(spec, radii, math.pi / 2),
                       light_profile(spec, radii, -math.pi / 2))
    f2 = alpha * (1 + np.abs(inner)) + beta * (1 - (1 - np.abs(inner))) + gamma * light
    return float(radii[int(np.argmax(f2))]), f2


def backwards_share(motors: np.ndarray) -> float:
    """Share of control steps whose mean wheel command is negative (driving backwards)."""
    m = np.asarray(motors, dtype=float).reshape(-1, 2)
    return float(np.mean(m.sum(axis=1) < 0)) if len(m) else math.nan


# -- claim 1: exploration ----------------------------------------------------------------------

def coverage_at(path_xy: np.ndarray, arena: ArenaLayout | dict, horizons: Sequence[int],
                cell: float = 0.05) -> list[float]:
    """`coverage` of the first `h` control steps of the path (pose 0 = the start) for each h."""
    p = np.asarray(path_xy)
    lay = as_layout(arena)
    return [coverage(p[: h + 1], lay, cell) for h in horizons]


def mean_clearance(path_xy: np.ndarray, arena: ArenaLayout | dict) -> float:
    """Mean distance (m) from the robot's centre to the nearest wall or obstacle surface."""
    return float(np.mean(as_layout(arena).clearance_many(np.asarray(path_xy)[:, :2])))


def ideal_sweep(arena: ArenaLayout | dict, step_m: float, cell: float = 0.05
                ) -> tuple[np.ndarray, np.ndarray]:
    """Coverage curve (control steps, coverage) of a near-ideal sweep with the true map: from
    the bottom-left free cell, always on to the nearest unvisited free cell along the
    shortest 4-neighbour path over free cells (breadth first, which sweeps row by row like a
    boustrophedon where it can); every cell passed counts. The robot moves `step_m` per
    control step and turns for free, so no real robot covers faster: the ceiling of claim 1
    (a strict row-by-row boustrophedon needs about 45 % more steps to 70 % in the obstacle
    arena, its rows being cut by the obstacles)."""
    free = free_cells(arena, cell)
    half = as_layout(arena).half
    cells = {tuple(i) for i in np.floor((free + half) / cell).astype(int)}
    here = min(cells, key=lambda c: (c[1], c[0]))
    visited = {here}
    steps, covered, dist = [0.0], [1], 0.0
    while True:
        prev: dict[tuple, tuple | None] = {here: None}
        queue, found = deque([here]), None
        while queue:  # breadth first to the nearest unvisited cell
            c = queue.popleft()
            if c not in visited:
                found = c
                break
            for d in ((1, 0), (0, 1), (-1, 0), (0, -1)):
                n = (c[0] + d[0], c[1] + d[1])
                if n in cells and n not in prev:
                    prev[n] = c
                    queue.append(n)
        if found is None:  # every reachable cell visited
            break
        route = [found]
        while prev[route[-1]] is not None:
            route.append(prev[route[-1]])
        for c in reversed(route[:-1]):
            dist += cell
            if c not in visited:
                visited.add(c)
                steps.append(dist / step_m)
                covered.append(len(visited))
        here = found
    return np.array(steps), np.array(covered) / len(cells)


def sweep_step(spec: TaskSpec) -> float:
    """Distance (m) a robot driving straight at full speed covers in one control step."""
    return spec.robot.max_speed * SPEED_UNIT * spec.robot.control_period


@dataclass
class Exploration:
    seed: int
    f1: float  # fitness of the task's own episode (steps and collision rule of `spec`)
    collided_f1: bool  # that episode ended in a collision
    coverage: list[float]  # at each horizon, from one long episode that runs on after contact
    collided: bool  # the long episode touched a wall or an obstacle
    clearance: float  # mean distance to the nearest wall or obstacle (long episode)
    backwards: float  # share of steps driving backwards (long episode)
    path: np.ndarray


def exploration(genome: Genome, spec: TaskSpec, starts: int = 10,
                horizons: Sequence[int] = (5000, 20000), seed0: int = 1000
                ) -> list[Exploration]:
    """Claim 1 from `starts` fresh starts: the task's episode as evolution scores it (F1, its
    collision) and one episode of max(horizons) steps that does not stop at a contact, for
    coverage at each horizon, collisions, wall distance and driving direction."""
    seeds = [seed0 + k for k in range(starts)]
    scored = Rollout(spec).run_starts(genome, seeds)
    long = dataclasses.replace(spec, steps=int(max(horizons)), terminate_on_collision=False)
    out = []
    for s, r, lr in zip(seeds, scored, Rollout(long).run_starts(genome, seeds, trace=True),
                        strict=True):
        pose = lr.trace["pose"]
        out.append(Exploration(s, r.fitness, r.collided, coverage_at(pose, spec.layout, horizons),
                               lr.collided, mean_clearance(pose, spec.layout),
                               backwards_share(lr.trace["motors"]), pose))
    return out


def reference(name: str) -> Genome:
    """A hand-built reference controller shipped with the package (references/NAME.json)."""
    path = REFERENCES / f"{name}.json"
    if not path.is_file():
        known = sorted(p.stem for p in REFERENCES.glob("*.json"))
        raise ValueError(f"no reference controller {name!r}; known: {', '.join(known)}")
    return Genome.load(path)


REFERENCE_NAMES = ("braitenberg_explorer", "wall_follower")
#: The wall-distance axis of `nearest_reference` is measured in units of this many m, so that
#: 10 cm of mean wall distance weighs as much as all of the coverage.
CLEARANCE_SCALE = 0.10


def nearest_reference(coverage_long: float, clearance: float,
                      references: dict[str, tuple[float, float]]) -> str:
    """Which reference a controller resembles: the nearest in (coverage at the long horizon,
    mean wall distance / CLEARANCE_SCALE), Euclidean. `references` maps a name to its
    (coverage, clearance) medians measured the same way."""
    def d(v: tuple[float, float]) -> float:
        return math.hypot(coverage_long - v[0], (clearance - v[1]) / CLEARANCE_SCALE)
    return min(references, key=lambda k: d(references[k]))


# -- claim 6: bistable elements ----------------------------------------------------------------

@dataclass(frozen=True)
class Element:
    """A positive feedback loop: `neurons` in loop order (smallest id first), the loop's
    synapse weights (neurons[k] -> neurons[k+1], the last back to the first) and their
    product, the loop gain (> 1: two stable states of the linearised loop)."""

    neurons: tuple[int, ...]
    weights: tuple[float, ...]
    gain: float

    @property
    def length(self) -> int:
        return len(self.neurons)

    @property
    def kind(self) -> str:
        return "self-loop" if self.length == 1 else f"{self.length}-neuron loop"


def bistable_elements(genome: Genome, max_length: int = 3) -> list[Element]:
    """Every simple cycle of up to `max_length` non-input neurons (outputs included) whose
    loop gain, the product of its weights, exceeds 1: a self-loop with w > 1, a two-neuron
    loop a -> b -> a with w_ab * w_ba > 1, and so on (an odd number of inhibitory synapses
    makes the gain negative: an oscillator, not a switch)."""
    nodes = sorted(genome.noninput_ids)
    succ: dict[int, list[int]] = {n: [] for n in nodes}
    for (a, b) in genome.synapses:
        if a in succ and b in succ:
            succ[a].append(b)
    out = []

    def walk(path: list[int], gain: float, weights: list[float]) -> None:
        start, last = path[0], path[-1]
        for n in sorted(succ[last]):
            w = genome.synapses[(last, n)]
            if n == start:
                g = gain * w
                if g > 1.0:
                    out.append(Element(tuple(path), tuple(weights + [w]), g))
            elif n > start and n not in path and len(path) < max_length:
                walk(path + [n], gain * w, weights + [w])

    for n in nodes:  # each cycle once: started from its smallest neuron
        walk([n], 1.0, [])
    return out


def loop_interval(genome: Genome, el: Element, settle: int = 200,
                  points: int = 801) -> tuple[float, float] | None:
    """The hysteresis interval of an element: the range of external input I to its first
    neuron (everything but the loop's own synapse into it, bias excluded) over which a slow
    sweep up and then down settles in different states, the other loop neurons getting only
    their bias and the loop. For a self-loop this is `bistable_interval(w, bias)`."""
    bias = [genome.bias.get(n, 0.0) for n in el.neurons]
    span = sum(abs(w) for w in el.weights) + sum(abs(b) for b in bias) + 1.0
    grid = np.linspace(-span, span, points)
    k = el.length
    o = np.zeros(k)

    def settle_at(inp: float) -> float:
        for _ in range(settle):
            new = np.empty(k)
            for j in range(k):
                a = bias[j] + el.weights[j - 1] * o[j - 1] + (inp if j == 0 else 0.0)
                new[j] = math.tanh(a)
            o[:] = new
        return float(o[0])

    up = np.array([settle_at(v) for v in grid])
    down = np.array([settle_at(v) for v in grid[::-1]])[::-1]
    differ = np.abs(up - down) > 1e-2
    if not differ.any():
        return None
    return float(grid[differ].min()), float(grid[differ].max())


@dataclass
class Drive:
    element: Element
    interval: tuple[float, float] | None
    input_min: float
    input_max: float
    driven: bool  # the net input went below the lower and above the upper threshold
    switches: int  # sign changes of the first neuron's output (the zero start not counted)


def network_states(genome: Genome, spec: TaskSpec, trace: dict[str, np.ndarray]
                   ) -> tuple[Network, np.ndarray, np.ndarray]:
    """The network replayed on a rollout's recorded readings: (network, a (T, non-input)
    activations, o (T + 1, all neurons) outputs, row 0 the zero start). The network is
    deterministic given its inputs, so this is exactly what ran; with `robot.latency_steps` = L
    it acts at step t on the readings of step max(t - L, 0), as `Episode` does."""
    lag = int(spec.robot.latency_steps)
    net = Network(genome)
    net.reset()
    prox, light = trace["proximity"], trace["light"]
    n = len(trace["motors"])
    acts = np.empty((n, net.n_neurons - net.n_inputs))
    outs = np.zeros((n + 1, net.n_neurons))
    for t in range(n):
        seen = max(t - lag, 0)
        net.step(network_inputs(spec, prox[seen], light[seen]))
        acts[t] = net.activations
        outs[t + 1] = net.state
    return net, acts, outs


def drive_through(genome: Genome, spec: TaskSpec, trace: dict[str, np.ndarray],
                  elements: list[Element] | None = None) -> list[Drive]:
    """For each element: its external net input over the rollout (the first neuron's
    activation minus its bias and the loop's synapse into it) against its hysteresis
    interval; driven = the input crossed both switching thresholds."""
    elements = bistable_elements(genome) if elements is None else elements
    if not elements:
        return []
    net, acts, outs = network_states(genome, spec, trace)
    out = []
    for el in elements:
        first, last = el.neurons[0], el.neurons[-1]
        row = net.index[first] - net.n_inputs
        loop_in = el.weights[-1] * outs[:-1, net.index[last]]
        ext = acts[:, row] - genome.bias.get(first, 0.0) - loop_in
        iv = loop_interval(genome, el)
        o = outs[1:, net.index[first]]
        sign = np.sign(o[np.abs(o) > 1e-6])
        switches = int(np.sum(sign[1:] != sign[:-1]))
        driven = iv is not None and ext.min() < iv[0] and ext.max() > iv[1]
        out.append(Drive(el, iv, float(ext.min()), float(ext.max()), bool(driven), switches))
    return out


def element_history(run: str | Path, max_length: int = 3) -> dict[str, Any]:
    """Bistable elements in the best of every generation (genomes/gen_*.json) and in the last
    population (checkpoint.json): counts per generation, how many generations each element
    (the same neurons) stays in the best without a break, and the population's share of
    individuals holding one (ENS3 runs; NaN for NEAT and CMA-ES, whose checkpoint holds no
    population of our genomes)."""
    rd = RunDir(run)
    gens = rd.generations()
    per_gen, spans, open_ = [], [], {}
    for g in gens:
        els = {e.neurons: e for e in bistable_elements(rd.genome(g), max_length)}
        per_gen.append(len(els))
        for key in list(open_):
            if key not in els:
                spans.append(g - open_.pop(key))
        for key in els:
            open_.setdefault(key, g)
    end = gens[-1] + 1 if gens else 0
    spans += [end - s for s in open_.values()]
    pop_share = math.nan
    ck = rd.checkpoint_data()
    # an ENS3 state lists its population as genomes in our format; NEAT's holds neat-python
    # genomes and CMA-ES's a distribution, not individuals: no population share for them
    pop = ck["state"].get("population") if ck is not None else None
    if isinstance(pop, list) and all(isinstance(e, dict) and "genome" in e for e in pop):
        holds = [bool(bistable_elements(Genome.from_dict(e["genome"]), max_length)) for e in pop]
        pop_share = float(np.mean(holds)) if holds else math.nan
    return {"generations": gens, "per_generation": per_gen,
            "generations_with": int(sum(c > 0 for c in per_gen)),
            "persistence": sorted(spans, reverse=True),
            "longest_persistence": max(spans, default=0),
            "population_share": pop_share}


# -- claim 7: transfer from many starts --------------------------------------------------------

@dataclass
class Transfer:
    ratios: list[float]  # robot / simulated fitness per start (NaN where the sim scored 0)
    reports: list[CheckResult]
    twin: str  # which robot model the virtual Khepera ran (e.g. "measured")

    @property
    def median(self) -> float:
        r = [x for x in self.ratios if x == x]
        return float(np.median(r)) if r else math.nan

    @property
    def spread(self) -> tuple[float, float]:
        """The 10th and 90th percentiles of the ratio over starts."""
        r = [x for x in self.ratios if x == x]
        if not r:
            return (math.nan, math.nan)
        return float(np.percentile(r, 10)), float(np.percentile(r, 90))


def transfer_starts(genome_file: str | Path, task: str | TaskSpec, seeds: Sequence[int],
                    duration: float = 30.0, baud: int = 38400, twin: str = "measured",
                    day: int | None = None) -> Transfer:
    """`transfer check` of one genome on the virtual Khepera from every seed in `seeds` (each
    a matching start in simulation and on the robot): the spread of the fitness ratio, not a
    single draw. The virtual Khepera answers as robot model `twin` (the check's `robot=`:
    "measured" is the twin of the measured Khepera II, "model" the task's IR model; `day`:
    which measured day's twin, default the check's)."""
    from .transfer.check import check

    reports = [check(genome_file, task, port="virtual", seed=int(s), duration=duration,
                     baud=baud, robot=twin, day=day) for s in seeds]
    ratios = [float(r.fitness_ratio) for r in reports]
    return Transfer(ratios, reports, twin)
