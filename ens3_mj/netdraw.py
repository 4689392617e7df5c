"""Where to draw the neurons and synapses of a Genome: the layout of the paper's Figures 2 and 4.

Input units sit around the robot at the bearing of their sensor on the Khepera body (read from
the sensor sites of models/khepera.xml), proximity inputs on an inner ring and light inputs on
an outer ring, so a glance tells which side of the robot feeds a synapse. Output units sit at
their wheels (left motor on the robot's left), hidden units on a disc inside the body.

Coordinates are plain drawing units with the robot's front pointing up (+y) and its left to
the left (-x); the body circle has radius 1. Nothing here depends on Rerun, so matplotlib
notebooks can draw the same picture:

    d = netdraw.draw(genome)
    for n in d.nodes: plt.scatter(n.x, n.y, color=np.array(n.color) / 255)
    for e in d.edges: plt.plot(*e.points.T, color=np.array(e.color) / 255, lw=e.width * 200)
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .ens3.genome import Genome
from .paths import model_path

BODY_RADIUS = 1.0  # the robot's outline in drawing units
RING_RADIUS = {"proximity": 1.0, "light": 1.32}  # input rings, on and outside the body
OUTPUT_RADIUS = 0.72  # output units at the wheels, at bearing +-90 degrees
HIDDEN_RADIUS = 0.55  # hidden units fill a disc of this radius
HIDDEN_CENTRE = (0.0, 0.12)
NODE_RADIUS = 0.075  # drawn node size; edges stop at the node's border
LOOP_RADIUS = 0.085  # self-connection loop size
RECIPROCAL_OFFSET = 0.035  # a->b and b->a are drawn side by side, this far apart

# RGB colours by unit kind (inputs dark as the paper's black circles) and by synapse sign.
KIND_COLORS: dict[str, tuple[int, int, int]] = {
    "proximity": (45, 45, 45),
    "light": (170, 130, 0),
    "input": (90, 90, 90),
    "output": (30, 150, 70),
    "hidden": (140, 70, 200),
}
EXCITATORY = (215, 50, 40)  # positive weight
INHIBITORY = (40, 90, 215)  # negative weight

_GOLDEN = math.pi * (3.0 - math.sqrt(5.0))


@dataclass(frozen=True)
class NodeDraw:
    """One neuron: id, label, kind (proximity/light/input/output/hidden), position, colour."""

    id: int
    label: str
    kind: str
    x: float
    y: float
    color: tuple[int, int, int]
    bias: float | None  # None for inputs (linear buffers have no bias)


@dataclass(frozen=True)
class EdgeDraw:
    """One synapse: a polyline from the source border to the target border (a loop for a
    self-connection), the point for its weight label, and its colour and width."""

    source: int
    target: int
    weight: float
    points: np.ndarray  # (n, 2)
    label_pos: tuple[float, float]
    color: tuple[int, int, int]
    width: float  # drawing units, grows with |weight|

    @property
    def is_self_loop(self) -> bool:
        return self.source == self.target


@dataclass(frozen=True)
class NetworkDrawing:
    nodes: list[NodeDraw]
    edges: list[EdgeDraw]

    def positions(self) -> dict[int, tuple[float, float]]:
        return {n.id: (n.x, n.y) for n in self.nodes}


@lru_cache(maxsize=1)
def sensor_sites() -> dict[str, tuple[float, float, float]]:
    """Sensor site name (ir0..ir7, ls0..ls7) -> (x, y, heading rad) in the robot frame (m)."""
    root = ET.parse(model_path("khepera.xml")).getroot()
    sites: dict[str, tuple[float, float, float]] = {}
    for site in root.iter("site"):
        name = site.get("name", "")
        if name[:2] in ("ir", "ls") and name[2:].isdigit():
            x, y, _ = (float(v) for v in site.get("pos", "0 0 0").split())
            yaw = float((site.get("euler") or "0 0 0").split()[2])
            sites[name] = (x, y, math.radians(yaw))
    return sites


def sensor_bearing(label: str) -> float | None:
    """Bearing (rad, 0 = straight ahead, positive to the robot's left) of the sensor behind an
    input label like 'ir3' or 'ls5', from its site position on the body; None if unknown.

    The position bearing, not the optical heading, because the two front (and the two rear)
    sensors share a heading but sit side by side."""
    site = sensor_sites().get(label)
    if site is None:
        return None
    return math.atan2(site[1], site[0])


def _on_ring(bearing: float, radius: float, centre: tuple[float, float] = (0.0, 0.0)
             ) -> tuple[float, float]:
    # robot frame (x forward, y left) -> drawing (front up, left to the left)
    return centre[0] - radius * math.sin(bearing), centre[1] + radius * math.cos(bearing)


def layout(genome: Genome) -> list[NodeDraw]:
    """Positions of every neuron of `genome`, in network order (inputs, outputs, hidden)."""
    nodes: list[NodeDraw] = []
    others = [i for i, lab in enumerate(genome.inputs) if sensor_bearing(lab) is None]
    for i, lab in enumerate(genome.inputs):
        bearing = sensor_bearing(lab)
        kind = {"ir": "proximity", "ls": "light"}.get(lab[:2], "input")
        if bearing is None:  # an input with no sensor site: spread them over the rear
            k = others.index(i)
            bearing = math.pi + (k - (len(others) - 1) / 2) * 0.25
            kind = "input"
        x, y = _on_ring(bearing, RING_RADIUS.get(kind, 1.6))
        nodes.append(NodeDraw(i, lab, kind, x, y, KIND_COLORS[kind], None))
    n_out = genome.n_outputs
    for k, nid in enumerate(genome.output_ids):
        # left wheel first: bearings from +90 deg (left) to -90 deg (right)
        bearing = math.pi / 2 - (math.pi * k / (n_out - 1) if n_out > 1 else math.pi / 2)
        x, y = _on_ring(bearing, OUTPUT_RADIUS)
        nodes.append(NodeDraw(nid, genome.label(nid), "output", x, y, KIND_COLORS["output"],
                              float(genome.bias.get(nid, 0.0))))
    hidden = sorted(genome.hidden)  # by id: an older neuron keeps its place as others appear
    n_h = len(hidden)
    for k, nid in enumerate(hidden):
        # Vogel's sunflower: any number of units fills the disc without overlap
        r = HIDDEN_RADIUS * math.sqrt((k + 1) / n_h) if n_h > 1 else 0.0
        theta = k * _GOLDEN + math.pi / 2
        x = HIDDEN_CENTRE[0] + r * math.cos(theta)
        y = HIDDEN_CENTRE[1] + r * math.sin(theta)
        nodes.append(NodeDraw(nid, genome.label(nid), "hidden", x, y, KIND_COLORS["hidden"],
                              float(genome.bias.get(nid, 0.0))))
    return nodes


def edge_color(weight: float) -> tuple[int, int, int]:
    return EXCITATORY if weight >= 0 else INHIBITORY


def edge_width(weight: float, scale: float) -> float:
    """Line width in drawing units: thin for weak synapses, up to ~6x thicker for the strongest."""
    s = min(abs(weight) / scale, 1.0) if scale > 0 else 0.0
    return 0.006 + 0.03 * s


def _loop(x: float, y: float) -> tuple[np.ndarray, tuple[float, float]]:
    """A self-connection: a small circle touching the node on its outward side."""
    norm = math.hypot(x, y)
    ux, uy = (x / norm, y / norm) if norm > 1e-9 else (0.0, 1.0)
    cx, cy = x + ux * (NODE_RADIUS + LOOP_RADIUS * 0.8), y + uy * (NODE_RADIUS + LOOP_RADIUS * 0.8)
    start = math.atan2(y - cy, x - cx)
    angles = start + np.linspace(0.35, 2 * math.pi - 0.35, 24)
    pts = np.column_stack([cx + LOOP_RADIUS * np.cos(angles), cy + LOOP_RADIUS * np.sin(angles)])
    return pts, (cx + ux * LOOP_RADIUS * 1.6, cy + uy * LOOP_RADIUS * 1.6)


def draw(genome: Genome, weight_scale: float | None = None) -> NetworkDrawing:
    """Nodes and edges of `genome` ready to draw. `weight_scale` is the |weight| drawn widest
    (default: the largest |weight| of this genome)."""
    nodes = layout(genome)
    pos = {n.id: (n.x, n.y) for n in nodes}
    weights = genome.synapses
    if weight_scale is None:
        weight_scale = max((abs(w) for w in weights.values()), default=1.0) or 1.0
    edges: list[EdgeDraw] = []
    for (s, t) in sorted(weights):
        w = weights[(s, t)]
        if s == t:
            pts, label_pos = _loop(*pos[s])
        else:
            (x0, y0), (x1, y1) = pos[s], pos[t]
            dx, dy = x1 - x0, y1 - y0
            length = math.hypot(dx, dy) or 1e-9
            ux, uy = dx / length, dy / length
            off = RECIPROCAL_OFFSET if (t, s) in weights else 0.0
            # shift to the right of the direction of travel, so a->b and b->a do not overlap
            ox, oy = uy * off, -ux * off
            trim = min(NODE_RADIUS, length / 3)
            a = (x0 + ux * trim + ox, y0 + uy * trim + oy)
            b = (x1 - ux * trim + ox, y1 - uy * trim + oy)
            pts = np.array([a, b])
            label_pos = ((a[0] + b[0]) / 2 + ox, (a[1] + b[1]) / 2 + oy)
        edges.append(EdgeDraw(s, t, float(w), pts, label_pos, edge_color(w),
                              edge_width(w, weight_scale)))
    return NetworkDrawing(nodes, edges)


def body_outline(n: int = 64) -> np.ndarray:
    """The robot's body circle in drawing units, (n+1, 2) closed."""
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return np.column_stack([BODY_RADIUS * np.cos(a), BODY_RADIUS * np.sin(a)])
