"""Drawing into a Rerun stream: the static scene (arena, robot, plot styles), a network, and
one traced episode. Shared by evolve's recorder and `python -m ens3_mj.replay`; every entity
path comes from `entities`."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import netdraw
from ..config import TaskSpec
from ..layout import circle
from ..robot import dimensions
from . import entities as E
from .stream import set_index

if TYPE_CHECKING:
    import rerun as rr

    from ..ens3.genome import Genome
    from ..evaluation import RolloutResult

COLLISION_TOLERANCE = 0.0015  # m: centre closer than radius + this to a surface = contact
GRAPH_SCALE = 200.0  # netdraw units -> graph view units
MAX_WEIGHT_LABELS = 16  # more synapses than this: weights on hover only, the labels would pile up

# colours (RGB)
WALL = (150, 150, 150)
OBSTACLE = (110, 110, 110)
LAMP = (255, 200, 0)
PATH = (40, 120, 220)
START = (40, 170, 70)
COLLISION = (230, 30, 30)
ROBOT = (40, 120, 40)
SERIES = [(228, 26, 28), (55, 126, 184), (77, 175, 74), (152, 78, 163), (255, 127, 0),
          (166, 86, 40), (247, 129, 191), (90, 90, 90)]
MOTOR_COLORS = [(30, 150, 70), (200, 60, 160)]


# -- static scene ----------------------------------------------------------------------------

def _rgba(rgb: tuple[int, int, int], alpha: int = 255) -> tuple[int, int, int, int]:
    return (*rgb, alpha)


def log_scene(rec: rr.RecordingStream, spec: TaskSpec) -> None:
    """Static: the arena (walls, obstacles, fixed lamps), the robot's body and sensor sites,
    and the styles of the behaviour plots."""
    import rerun as rr

    arena = spec.layout
    # Rerun's 2-D views put +y down; flip the whole arena so north is up, as in MuJoCo's top view
    rec.log(E.ARENA, rr.Transform3D(mat3x3=np.diag([1.0, -1.0, 1.0])), static=True)
    walls, obstacles = arena.outlines()
    rec.log(E.WALLS, rr.LineStrips2D(walls, colors=[WALL], radii=[0.004]), static=True)
    if obstacles:
        rec.log(E.OBSTACLES, rr.LineStrips2D(
            obstacles, colors=[OBSTACLE], radii=[0.003],
            labels=[ob.name for ob in arena.obstacles], show_labels=False),
            static=True)
    lamps = arena.lamps
    if lamps:
        if arena.lamp_motion is None:
            pos = [arena.lamp_position(i, 0.0)[:2] for i in range(len(lamps))]
            rec.log(E.LAMPS, rr.Points2D(pos, colors=[LAMP], radii=[0.015],
                                                labels=[lamp.name for lamp in lamps]),
                    static=True)
        else:
            r = arena.lamp_motion.radius
            rec.log(E.LAMP_ORBIT, rr.LineStrips2D([circle(0.0, 0.0, r, 96)],
                                                    colors=[_rgba(LAMP, 90)], radii=[0.001]),
                    static=True)
    # the robot's body, in the robot frame (x forward, y left, metres)
    dims = dimensions()
    rec.log(E.ROBOT_BODY, rr.LineStrips2D([circle(0.0, 0.0, dims.body_radius)],
                                          colors=[ROBOT], radii=[0.0015]), static=True)
    rec.log(E.ROBOT_HEADING, rr.Arrows2D(origins=[(0.0, 0.0)], vectors=[(0.022, 0.0)],
                                         colors=[ROBOT], radii=[0.0012]), static=True)
    wheel = (dims.wheel_radius, dims.wheel_half_width)
    rec.log(E.ROBOT_WHEELS, rr.Boxes2D(centers=[(0.0, dims.wheel_y), (0.0, -dims.wheel_y)],
                                       half_sizes=[wheel] * 2,
                                       colors=[(30, 30, 30)]), static=True)
    sites = netdraw.sensor_sites()
    ir = [sites[f"ir{i}"][:2] for i in range(8)]
    rec.log(E.ROBOT_IR, rr.Points2D(ir, radii=[0.0025], colors=[(70, 70, 70)],
                                           labels=[f"ir{i}" for i in range(8)],
                                           show_labels=False), static=True)
    if spec.uses_light:  # same sites as the IR sensors; drawn 5 mm inside so both show
        ls = [np.asarray(p) * (1 - 0.005 / math.hypot(*p)) for p in ir]
        rec.log(E.ROBOT_LS, rr.Points2D(ls, radii=[0.002], colors=[(120, 100, 0)],
                                               labels=[f"ls{i}" for i in range(8)],
                                               show_labels=False), static=True)
    rec.log(E.DRAWING_BODY, rr.LineStrips2D([_flip(netdraw.body_outline())],
                                            colors=[(170, 170, 170)], radii=[0.006]),
            static=True)
    rec.log(E.BEHAVIOUR_PROXIMITY, rr.SeriesLines(names=[f"ir{i}" for i in range(8)],
                                                    colors=SERIES), static=True)
    if spec.uses_light:
        rec.log(E.BEHAVIOUR_LIGHT, rr.SeriesLines(names=[f"ls{i}" for i in range(8)],
                                                    colors=SERIES), static=True)
    rec.log(E.BEHAVIOUR_MOTORS, rr.SeriesLines(names=["motor_left", "motor_right"],
                                                 colors=MOTOR_COLORS), static=True)
    rec.log(E.BEHAVIOUR_REWARD, rr.SeriesLines(names=["reward"], colors=[(90, 90, 90)]),
            static=True)


def log_evolution_styles(rec: rr.RecordingStream) -> None:
    import rerun as rr

    styles = {"fitness/best": ("best", (215, 50, 40)), "fitness/mean": ("mean", (55, 126, 184)),
              "fitness/median": ("median", (77, 175, 74)),
              "size/best_hidden": ("best hidden", (140, 70, 200)),
              "size/mean_hidden": ("mean hidden", (200, 160, 230)),
              "size/best_synapses": ("best synapses", (255, 127, 0)),
              "size/mean_synapses": ("mean synapses", (255, 200, 140)),
              "population": ("population", (90, 90, 90)),
              "evals_per_s": ("evaluations / s", (40, 120, 220))}
    for name, (label, color) in styles.items():
        rec.log(E.evolution(name), rr.SeriesLines(names=[label], colors=[color]), static=True)


# -- network ---------------------------------------------------------------------------------

def _flip(xy: Any) -> np.ndarray:
    """netdraw's y-up drawing -> Rerun's y-down 2-D views."""
    a = np.asarray(xy, dtype=float).reshape(-1, 2).copy()
    a[:, 1] *= -1
    return a


def _bias_label(n: netdraw.NodeDraw) -> str:
    """'motor_left b=-0.16' (ASCII sign, two decimals); the name alone when there is no bias."""
    return n.label if not n.bias else f"{n.label} b={n.bias:+.2f}"


def log_network(rec: rr.RecordingStream, genome: Genome, static: bool = False) -> None:
    """The genome as a graph (/network/graph: one node per neuron, labelled with its name, one
    edge per synapse; Rerun's graph edges carry no label or style, so the numbers are not put
    there) and as a drawing (/network_drawing): arrows coloured by sign and as wide as |weight|,
    one weight label per synapse (shown when there are at most MAX_WEIGHT_LABELS, else on
    hover) and the neurons with their biases."""
    import rerun as rr

    d = netdraw.draw(genome)
    nodes, edges = d.nodes, d.edges
    pos = _flip([(n.x, n.y) for n in nodes]) * GRAPH_SCALE
    rec.log(E.NETWORK_GRAPH,
            rr.GraphNodes([str(n.id) for n in nodes], positions=pos,
                          colors=[n.color for n in nodes], labels=[n.label for n in nodes],
                          radii=[netdraw.NODE_RADIUS * GRAPH_SCALE] * len(nodes),
                          show_labels=True),
            rr.GraphEdges([(str(e.source), str(e.target)) for e in edges], graph_type="directed"),
            static=static)
    # the drawing (Spatial2D): arrows for synapses, loops for self-connections
    straight = [e for e in edges if not e.is_self_loop]
    loops = [e for e in edges if e.is_self_loop]
    a = _flip([e.points[0] for e in straight])
    b = _flip([e.points[-1] for e in straight])
    rec.log(E.DRAWING_SYNAPSES,
            rr.Arrows2D(origins=a, vectors=b - a, colors=[e.color for e in straight],
                        radii=[e.width / 2 for e in straight]), static=static)
    rec.log(E.DRAWING_SELF_LOOPS,
            rr.LineStrips2D([_flip(e.points) for e in loops], colors=[e.color for e in loops],
                            radii=[e.width / 2 for e in loops]), static=static)
    rec.log(E.DRAWING_WEIGHTS,
            rr.Points2D(_flip([e.label_pos for e in edges]), radii=[0.004],
                        colors=[e.color for e in edges],
                        labels=[f"{e.weight:+.2f}" for e in edges],
                        show_labels=len(edges) <= MAX_WEIGHT_LABELS), static=static)
    rec.log(E.DRAWING_NEURONS,
            rr.Points2D(_flip([(n.x, n.y) for n in nodes]), radii=[netdraw.NODE_RADIUS],
                        colors=[n.color for n in nodes], labels=[_bias_label(n) for n in nodes],
                        show_labels=True), static=static)


# -- one replayed episode --------------------------------------------------------------------

def collision_steps(spec: TaskSpec, pose: np.ndarray, collided: bool) -> np.ndarray:
    """Steps at which the robot comes into contact with a wall or obstacle (the first step of
    each contact), from the replayed path; the last step when the episode ended in one."""
    touching = (spec.layout.clearance_many(pose[:, :2])
                < dimensions().body_radius + COLLISION_TOLERANCE)
    starts = np.flatnonzero(touching & ~np.concatenate([[False], touching[:-1]]))
    if collided and not starts.size:
        starts = np.array([len(pose) - 1])
    return starts


def _rgba_u32(r: np.ndarray, g: np.ndarray, b: np.ndarray) -> np.ndarray:
    return ((r.astype(np.uint32) << 24) | (g.astype(np.uint32) << 16)
            | (b.astype(np.uint32) << 8) | np.uint32(255))


def _activity_colors(values: np.ndarray, lo_rgb: tuple, hi_rgb: tuple) -> np.ndarray:
    """values in [0, 1], shape (n, 8) -> RGBA u32 per value, from lo_rgb to hi_rgb."""
    v = np.clip(values, 0.0, 1.0).ravel()
    ch = [np.rint(lo + (hi - lo) * v) for lo, hi in zip(lo_rgb, hi_rgb, strict=True)]
    return _rgba_u32(*ch)


def replay_line(replay: RolloutResult, spec: TaskSpec) -> str:
    x, y, yaw = replay.start_pose
    if replay.failed:
        return (f"**replay**: numerically unstable at step {replay.steps}; scored "
                f"{replay.fitness:.1f}")
    end = "collided" if replay.collided else "no collision"
    return (f"**replay**: fitness {replay.fitness:.2f} in {replay.steps}/{spec.steps} steps, "
            f"{end}; start ({x:+.3f}, {y:+.3f}) m, {math.degrees(yaw):+.0f} deg")


def sampled_steps(n: int, every: int) -> np.ndarray:
    """Steps 0, every, 2 * every, ... of an n-point trace, and its last step."""
    steps = np.arange(0, n, max(1, int(every)))
    return steps if not n or steps[-1] == n - 1 else np.append(steps, n - 1)


def log_episode(rec: rr.RecordingStream, spec: TaskSpec, replay: RolloutResult, index: str,
                value: int, offset: int, every: int = 1) -> None:
    """One traced episode: its path (every step), start and collisions at (`index`=value,
    step=offset), and its poses, readings, motor signals and rewards at every `every`-th step
    from step `offset` on (columnar: a handful of send_columns calls, whatever the length)."""
    import rerun as rr

    tr = replay.trace
    if not tr or "pose" not in tr:  # a failed rollout carries no trace
        return
    pose = tr["pose"]
    n = len(pose)
    set_index(rec, index, value, offset)
    rec.log(E.PATH, rr.LineStrips2D([pose[:, :2]], colors=[PATH], radii=[0.0025]))
    rec.log(E.START_POSE, rr.Points2D([pose[0, :2]], colors=[START], radii=[0.008],
                                        labels=["start"]))
    hits = collision_steps(spec, pose, replay.collided)
    rec.log(E.COLLISIONS, rr.Points2D(pose[hits, :2], colors=[COLLISION], radii=[0.012],
                                       labels=["collision"] * len(hits)))
    # the final pose on the `index` timeline alone (robot, lamps): where the replay ended
    rec.reset_time()
    rec.set_time(index, sequence=int(value))
    rec.log(E.ROBOT, rr.Transform3D(translation=[pose[-1, 0], pose[-1, 1], 0.0],
                                   quaternion=_quat(pose[-1:, 2])[0]))
    lamps = tr.get("lamps")
    moving = lamps is not None and lamps.size and spec.layout.lamp_motion is not None
    if moving:
        rec.log(E.LAMPS, rr.Points2D(lamps[-1, :, :2], colors=[LAMP], radii=[0.015]))
    rec.reset_time()
    k = sampled_steps(n, every)  # trace rows kept
    steps = offset + k
    idx = [rr.TimeColumn(E.STEP, sequence=steps)]
    m = len(k)
    rec.send_columns(E.ROBOT, indexes=idx, columns=rr.Transform3D.columns(
        translation=np.column_stack([pose[k, :2], np.zeros(m)]), quaternion=_quat(pose[k, 2])))
    if moving:
        n_l = lamps.shape[1]
        rec.send_columns(E.LAMPS, indexes=idx, columns=rr.Points2D.columns(
            positions=lamps[k, :, :2].reshape(-1, 2), colors=[LAMP] * (m * n_l),
            radii=np.full(m * n_l, 0.015)).partition([n_l] * m))
    prox = tr["proximity"][k]
    rec.send_columns(E.BEHAVIOUR_PROXIMITY, indexes=idx,
                     columns=rr.Scalars.columns(scalars=prox))
    rec.send_columns(E.ROBOT_IR, indexes=idx, columns=rr.Points2D.columns(
        colors=_activity_colors(prox / 1023.0, (70, 70, 70), (255, 30, 30))).partition([8] * m))
    if spec.uses_light:
        light = tr["light"][k]
        rec.send_columns(E.BEHAVIOUR_LIGHT, indexes=idx,
                         columns=rr.Scalars.columns(scalars=light))
        rec.send_columns(E.ROBOT_LS, indexes=idx, columns=rr.Points2D.columns(
            colors=_activity_colors((500.0 - light) / 450.0, (120, 100, 0), (255, 230, 0))
        ).partition([8] * m))
    # motor signals and rewards belong to steps 1..n-1 (the step they produced)
    k1 = k[k >= 1]
    if k1.size:
        s1 = offset + k1
        idx1 = [rr.TimeColumn(E.STEP, sequence=s1)]
        rec.send_columns(E.BEHAVIOUR_MOTORS, indexes=idx1,
                         columns=rr.Scalars.columns(scalars=tr["motors"][k1 - 1]))
        rec.send_columns(E.BEHAVIOUR_REWARD, indexes=idx1,
                         columns=rr.Scalars.columns(scalars=tr["reward"][k1 - 1]))


def _quat(yaw: np.ndarray) -> np.ndarray:
    """Rotations about +z as Rerun's xyzw quaternions."""
    yaw = np.asarray(yaw, dtype=float)
    z = np.zeros_like(yaw)
    return np.column_stack([z, z, np.sin(yaw / 2), np.cos(yaw / 2)])


