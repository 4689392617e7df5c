"""The lockstep engine: raw-MuJoCo rollouts identical to the dm_control tasks, a batch at a time.

`Lockstep` compiles the task's MJCF once (the very model the composer task builds) and steps a
batch of episodes together, one MjData each: the physics per episode in C, then the sensor
post-processing of the whole batch as numpy operations, then one matrix-vector product per
network. Every number a rollout computes is elementwise over the batch or per episode, with
the same operations in the same order as `Episode` (which the composer task runs), so a
genome's trajectory, readings and fitness equal those of stepping `ens3_mj.load(task, seed)`,
bit for bit, whatever the batch holds (tests/test_evaluator.py checks it step by step).

Per control step and episode, the C work is `mj_step2` + `mj_step(substeps - 1)` + `mj_step1`
(with sensors enabled, so the rangefinders are cast at the new pose). That equals
`mj_step(substeps)` + `mj_kinematics` + `mj_sensorPos` of `Episode.step` exactly (`mj_step`
is `mj_step1` + `mj_step2`), without computing the kinematics twice. When the network acts on
readings at least one step old (`robot.latency_steps` >= 1, the default) and no light is
sensed, the same C calls run in two calls per robot instead of three (`_step_lagged`).
The two step orders live in their own modules, as mixins of `Lockstep`: split.py
(`_step_split`) and lagged.py (`_step_lagged`); this module holds the slots, the batch
arrays, the feeding and the results.

With BATCH_MIN or more episodes active, the lagged order keeps the robots' states in the rows
of one `mujoco.batch.Batch` (one thread: a worker process stays one core) and steps them all in
one call per substep kind (`LaggedOrder._step_lagged`); the library's results are bit-identical
to one MjData per simulation, and tests/test_lockstep_order.py pins the two paths to each other.

The sensing calls run on a copy of the model with the sensor flag on (`Lockstep._sensing`), so
each robot's C calls of a control step follow one another in one loop. The start of an episode
still toggles the model's `opt.disableflags` around its first casts, so one MjModel must not
be stepped from two threads at once (each process and each SimRobot has its own); options
changed on `Lockstep.model` after construction do not reach the copy.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

from ..config import TaskSpec
from ..ens3.genome import Genome
from ..ens3.network import Network
from ..episode import Episode, episode_seed, obstacle_reward, step_reward, window_mean
from ..sensors import (
    LIGHT_BRIGHT,
    LIGHT_DARK,
    N_SENSORS,
    PROX_MAX,
    light_noise,
    scale_light,
    scale_proximity,
)
from ._cfuncs import _dot
from .lagged import LaggedOrder
from .results import RolloutResult, worst_fitness
from .split import SplitOrder

#: Episodes stepped together in one process. Larger batches spread the fixed cost of each
#: numpy call over more episodes; see BENCHMARKS.md for the measurement behind the value.
DEFAULT_SLOTS = 64

#: Active episodes from which the lagged order steps them through one mujoco.batch.Batch (and
#: 3/4 of it, once there, before it goes back): with fewer, the Batch's fixed costs per control
#: step outweigh what it saves per robot over a Python loop of MjData (BENCHMARKS.md: 0.94x at
#: 50 robots, 1.00-1.02x at 25, 1.04-1.1x at 8-16).
BATCH_MIN = 32
#: ... and with light sensed, whose per-robot work outside the Batch is larger: measured on the
#: light bench population (BENCHMARKS.md), the Batch equals the loop at 12 robots and is
#: 1.08x faster at 25
LIGHT_BATCH_MIN = 16


assert (int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQVEL),
        int(mujoco.mjtWarning.mjWARN_BADQACC)) == (3, 4, 5)  # the indices step() reads
_SENSOR_FLAG = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)


def per_genome(seed: int | Sequence[int], n: int) -> list[int]:
    """The episode seed of each of `n` jobs: one seed for all (a generation's common random
    numbers) or a list with one per job (several episodes per genome, validation)."""
    if isinstance(seed, int | np.integer):
        return [int(seed)] * n
    seeds = [int(s) for s in seed]
    if len(seeds) != n:
        raise ValueError(f"{n} genomes but {len(seeds)} episode seeds")
    return seeds


def compile_task_model(spec: TaskSpec) -> tuple[mujoco.MjModel, list[int]]:
    """The MjModel of the task, compiled from the composer task's own MJCF, and the ids of
    its walls and obstacles, taken from the arena entity through `physics.bind` (as the task
    does), not rebuilt from their names."""
    from dm_control import mjcf

    from ..tasks import make_task

    arena = make_task(spec).root_entity
    physics = mjcf.Physics.from_mjcf_model(arena.mjcf_model)
    obstacles = [int(g) for g in physics.bind(arena.obstacle_geoms).element_id]
    return physics.model.ptr, obstacles


def compile_model(spec: TaskSpec) -> mujoco.MjModel:
    """The MjModel of the task, compiled from the composer task's own MJCF."""
    return compile_task_model(spec)[0]


_ONE = np.ones(1)  # the `constant` input group


def network_inputs(spec: TaskSpec, proximity: np.ndarray, light: np.ndarray) -> np.ndarray:
    """The network's input vector: the task's sensor groups, scaled, in config order."""
    parts = [scale_proximity(proximity) if g == "proximity" else scale_light(light)
             if g == "light" else _ONE for g in spec.inputs]
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


class SafeGrid:
    """Cells of the arena where the robot cannot touch a wall or an obstacle, so the contact
    list need not be searched: every robot geom that can take part in a contact lies within
    `reach` of the robot's root position (bounding spheres from the compiled model) and walls
    and obstacles are vertical prisms, so a horizontal clearance above reach (plus margins)
    rules any contact out. A geom with contype and conaffinity 0 and in no explicit pair
    never collides (MuJoCo's filter), so it does not count: the top plate would add 10 mm."""

    CELL = 0.005  # m

    def __init__(self, spec: TaskSpec, model: mujoco.MjModel, root_body: int,
                 reach: float | None = None) -> None:
        d = mujoco.MjData(model)
        mujoco.mj_forward(model, d)
        paired = set(model.pair_geom1.tolist()) | set(model.pair_geom2.tolist())
        robot = [g for g in range(model.ngeom)
                 if model.body_rootid[model.geom_bodyid[g]] == root_body
                 and (model.geom_contype[g] or model.geom_conaffinity[g] or g in paired)]
        # `reach`: another radius around the robot's root to keep clear (the IR rays')
        self.reach = reach if reach is not None else max(
            float(np.linalg.norm(d.geom_xpos[g] - d.xpos[root_body]))
            + float(model.geom_rbound[g]) for g in robot)
        margin = 2.0 * float(model.geom_margin.max()) + 1e-3
        half = spec.layout.half
        h = self.CELL
        # the arena's cells and a ring of unsafe cells around them
        self.n = n = int(math.ceil(2 * half / h)) + 2
        self.x0 = -half - h
        self.inv = 1.0 / h
        centres = self.x0 + (np.arange(n) + 0.5) * h
        cx, cy = np.meshgrid(centres, centres, indexing="ij")
        clear = spec.layout.clearance_many(np.stack((cx.ravel(), cy.ravel()), axis=1))
        free = (clear > self.reach + h * math.sqrt(0.5) + margin).reshape(n, n)
        free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
        self.cells = bytes(free.astype(np.uint8).ravel())  # cell (ix, iy) at ix * n + iy
        # lo < x < hi and lo < y < hi keeps the cell indices inside the ring: a point there
        # maps to a safe cell's row or column or a neighbour (rounding; the 1 mm above covers
        # a neighbour's half-diagonal), never off the grid
        k = np.flatnonzero(free.any(axis=0) | free.any(axis=1))
        self.lo, self.hi = ((self.x0 + h * int(k[0]), self.x0 + h * (int(k[-1]) + 1)) if len(k)
                            else (0.0, 0.0))

    def safe(self, x: float, y: float) -> bool:
        lo, hi, x0, inv = self.lo, self.hi, self.x0, self.inv
        return (lo < x < hi and lo < y < hi
                and self.cells[int((x - x0) * inv) * self.n + int((y - x0) * inv)] == 1)


# -- the lockstep engine -----------------------------------------------------------------------

@dataclass
class _Job:
    key: Hashable
    genome: Genome
    seed: int
    trace: bool


def floor_plane(model: mujoco.MjModel) -> float | None:
    """The height of the arena's floor when the geoms rays see (group 0) hold exactly one
    plane and it is horizontal; None otherwise (the culling and free lines of sight below
    then do not apply)."""
    g0 = np.flatnonzero(model.geom_group == 0)
    planes = [g for g in g0 if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    if len(planes) != 1 or not np.array_equal(model.geom_quat[planes[0]], [1, 0, 0, 0]):
        return None
    return float(model.geom_pos[planes[0]][2])


class RayCull:
    """When the 40 IR casts can be skipped exactly: with nothing the rays see (geom group 0:
    the floor, walls and obstacles) within PROX_RANGE of any ray origin, every ray reads "no
    hit", which every IR model reads as it reads a hit beyond range (checked here on the
    model's `readings`). Walls and obstacles are vertical prisms, so a horizontal clearance
    above the ray sites' radius + PROX_RANGE rules them out (a `SafeGrid` of that reach);
    the floor is ruled out while the robot is nearly level (tilt <= TILT_DEG, root height >=
    its rest height - 1 mm): the lowest ray then meets the floor beyond PROX_RANGE. `None` from
    `make` when that cannot hold (a second plane, a ray that meets the floor within range at
    the tilt bound, an IR model that reads a far hit otherwise than none)."""

    TILT_DEG = 2.0

    def __init__(self, grid: SafeGrid, zmin: float, q2max: float) -> None:
        self.grid, self.zmin, self.q2max = grid, zmin, q2max
        self._cells = np.frombuffer(grid.cells, dtype=np.uint8)

    @classmethod
    def make(cls, spec: TaskSpec, model: mujoco.MjModel, episode: Episode, root: int
             ) -> RayCull | None:
        from ..sensors import PROX_RANGE

        z0 = floor_plane(model)
        if z0 is None:
            return None
        d = mujoco.MjData(model)
        mujoco.mj_resetData(model, d)
        episode.start(d, (0.0, 0.0, 0.0))  # the rest pose at the origin (level)
        rmat = d.xmat[root].reshape(3, 3)
        sens = model.sensor_objid[model.sensor_type == mujoco.mjtSensor.mjSENS_RANGEFINDER]
        off = (d.site_xpos[sens] - d.xpos[root]) @ rmat  # ray origins in the robot's frame
        axis = d.site_xmat[sens].reshape(-1, 3, 3)[:, :, 2] @ rmat  # ray directions
        zr = float(d.xpos[root][2]) - 1e-3
        sd, cd = math.sin(math.radians(cls.TILT_DEG)), math.cos(math.radians(cls.TILT_DEG))
        h = zr - z0 + off[:, 2] * cd - np.hypot(off[:, 0], off[:, 1]) * sd  # lowest origin
        dz = axis[:, 2] * cd - np.hypot(axis[:, 0], axis[:, 1]) * sd  # steepest descent
        if (h <= 0).any() or ((dz < 0) & (h <= -dz * PROX_RANGE * 1.01)).any():
            return None
        far = [PROX_RANGE * (1 + 1e-9), PROX_RANGE * 1.5, 1.0, 1e3]
        n = episode.sensors.n_rays
        rng = np.random.default_rng(0)
        gain, offset = rng.uniform(0.5, 2.0, (1, 8)), rng.uniform(0.0, 80.0, (1, 8))
        ir = episode.ir
        for gg, oo in ((None, None), (gain, offset)):
            none = ir.readings(np.full((1, n), -1.0), gg, oo)
            if not all(np.array_equal(none, ir.readings(np.full((1, n), x), gg, oo))
                       for x in far):
                return None
        radius = float(np.hypot(off[:, 0], off[:, 1]).max()) + float(np.abs(off).max()) * sd
        grid = SafeGrid(spec, model, root, reach=radius + PROX_RANGE)
        return cls(grid, zr, (1.0 - cd) / 2.0)

    def clear_many(self, q: np.ndarray) -> np.ndarray:
        """`clear` of many robots at once: q (n, 6) holds each root's x y z qw qx qy."""
        g = self.grid
        x, y = q[:, 0], q[:, 1]
        ok = ((q[:, 2] >= self.zmin) & (q[:, 4] * q[:, 4] + q[:, 5] * q[:, 5] <= self.q2max)
              & (g.lo < x) & (x < g.hi) & (g.lo < y) & (y < g.hi))
        if ok.any():
            ix = ((x[ok] - g.x0) * g.inv).astype(np.intp)  # (positive: truncation as int())
            iy = ((y[ok] - g.x0) * g.inv).astype(np.intp)
            ok[ok] = self._cells[ix * g.n + iy] == 1
        return ok

    def clear(self, x: float, y: float, z: float, qx: float, qy: float) -> bool:
        """No ray of a robot whose root is at (x, y, z) with quaternion x, y parts qx, qy can
        hit anything within PROX_RANGE (n_z = 1 - 2 (qx^2 + qy^2) is the tilt's cosine)."""
        return z >= self.zmin and qx * qx + qy * qy <= self.q2max and self.grid.safe(x, y)


class _Slot:
    """One MjData of the batch, its cached array views and the episode running on it."""

    __slots__ = ("data", "rays", "sites", "xmat", "lamps", "ctrl", "qpos", "warning", "mocap",
                 "job", "wb", "x", "a", "n1", "nn", "collided", "failed", "start_pose", "rec",
                 "deadline", "cmv", "qmv", "wmv", "fail_at", "gains")

    def __init__(self, engine: Lockstep) -> None:
        m, ep = engine.model, engine.episode
        self.data = d = mujoco.MjData(m)
        v = ep.sensors.views(d)
        self.rays, self.sites, self.xmat, self.lamps = v.rays, v.sites, v.xmat, v.lamps
        self.ctrl = d.ctrl
        self.qpos = d.qpos
        self.warning = d.warning.number  # a live view, as dm_control's Physics keeps it
        # the same memory as memoryviews: a scalar read or write costs a third of numpy's
        self.cmv, self.qmv, self.wmv = (memoryview(d.ctrl), memoryview(d.qpos),
                                        memoryview(self.warning))
        self.fail_at = -1  # the step count a failure found early is reported at
        self.gains: list | None = None  # per step t, the motion noise's (gL, gR, gw) or None
        self.mocap = d.mocap_pos[ep.lamp_mocap] if ep.lamp_mocap >= 0 else None
        self.job: _Job | None = None
        self.wb = np.zeros((0, 0))
        self.x = self.a = np.zeros(0)
        self.n1 = self.nn = 0
        self.collided = False
        self.failed = False
        self.start_pose = (0.0, 0.0, 0.0)
        self.rec: dict[str, list] | None = None
        self.deadline = 0


class Lockstep(SplitOrder, LaggedOrder):
    """Roll out many genomes on one compiled model, `slots` episodes stepped together.

    `run(genomes, seed)` evaluates a list; `submit` + `step` feed it incrementally (the pool
    workers do, so that a freed slot takes the next genome at once). Each slot's numbers
    depend only on its own genome and seed.
    """

    def __init__(self, spec: TaskSpec, model: mujoco.MjModel | None = None, noise: bool = True,
                 slots: int = DEFAULT_SLOTS) -> None:
        self.spec = spec
        self.model, obstacles = compile_task_model(spec) if model is None else (model, None)
        # the same model with its sensors on: a sensing step is a call on this copy instead of
        # toggling the flag around a loop of its own (MjData does not care which of two equal
        # models steps it; only the sensor flag differs)
        self._sensing = copy.copy(self.model)
        self._sensing.opt.disableflags = self.model.opt.disableflags & ~_SENSOR_FLAG
        self.noise = noise
        self.capacity = max(1, int(slots))
        self.episode = ep = Episode(spec, self.model, noise=noise, obstacle_geoms=obstacles)
        self._ofit = ep.obstacle_fitness
        self.sense_light = ep.sense_light
        self.n_in = len(spec.input_labels)
        self.pending: deque[_Job] = deque()
        self.slots: list[_Slot] = []
        self.active: list[int] = []
        self.free: list[int] = []
        self._tables: dict[int, tuple] = {}  # seed -> start pose and noise gains
        self._motor: dict[int, np.ndarray | None] = {}  # seed -> motion-noise draws
        self._motor_gain: dict[int, np.ndarray | None] = {}  # seed -> (steps, 3) wheel gains
        self._motor_rows: dict[int, list | None] = {}  # the same as lists, for the lagged loop
        self._latency = ep.latency  # network inputs are this many control steps old
        self._seeds: dict[int, int] = {}  # seed -> active slots running it
        self._width = 1  # widest network (non-input neurons) among the active slots
        self._clock = 0  # control steps taken by this engine
        self._deadline: dict[int, list[int]] = {}  # clock -> slots whose episode ends then
        self._starts: dict[int, int] = {}  # deadline -> active slots with it (same t when one)
        self._tracing = 0  # active slots recording a trace
        self._lamp_table = ([ep.lamp_position(t) for t in range(spec.steps + 1)]
                            if ep.lamp_mocap >= 0 else [])
        root = self._robot_root()
        self._grid = SafeGrid(spec, self.model, root)
        # geom 0 is the floor in every arena (not an obstacle): contacts with it come first
        self._floor_first = not ep.obstacle_flags[0]
        # the lagged order (see `_step_lagged`): the network acts on readings >= 1 step old and
        # >= 2 physics steps per control step; light is sensed there when the lines of sight to
        # the lamps can be cast on one shared MjData (`_light_setup`)
        # (a user fitness function reads every quantity after the step: the split order)
        self._lagged = (self._latency >= 1 and ep.substeps >= 2 and ep.user_fitness is None
                        and (not self.sense_light or self._light_setup()))
        # the lagged order steps the robots' state rows through one mujoco.batch.Batch when
        # BATCH_MIN or more episodes run (`_step_lagged`), else each robot's MjData in a
        # Python loop (`_step_lagged_loop`); False: always the loop
        self._batched = True
        # the IR casts skipped where they cannot hit anything (lagged order: `RayCull`)
        self._cull = RayCull.make(spec, self.model, ep, root) if self._lagged else None
        self.culled = 0  # robot-steps whose IR casts were skipped (the bench reports them)
        self._bt: mujoco.batch.Batch | None = None
        self._in_batch = False  # the active episodes' states are in the batch's rows
        self._fresh: list[int] = []  # slots loaded since the last step (state in their MjData)
        rs, rx = ep.sensors._site_rows, ep.sensors._xmat_rows
        self._site_shape, self._xmat_shape = (rs.stop - rs.start, 3), (rx.stop - rx.start, 9)
        self._resize(0, 2)
        self.free.append(self._new_slot())

    def _light_setup(self) -> bool:
        """Light sensing for the lagged order, if it can be exact: the lines of sight to the
        lamps see geom group 0 only, so when every such geom is static (welded to the world)
        one MjData holds their poses for every robot (`_ray_data`), and the lamps' positions
        of every control step are tabled (`_lamp_xpos`, from the same kinematics the robots'
        MjData compute). False (the split order) if a group-0 geom can move."""
        m = self.model
        group0 = np.flatnonzero(m.geom_group == 0)
        if (m.body_weldid[m.geom_bodyid[group0]] != 0).any():
            return False
        ep = self.episode
        self._ray_data = d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        rows = ep.sensors._lamp_rows
        if ep.lamp_mocap >= 0:
            table = []
            for t in range(self.spec.steps + 1):
                d.mocap_pos[ep.lamp_mocap] = ep.lamp_position(t)
                mujoco.mj_kinematics(m, d)
                table.append(d.xpos[rows].copy())
            self._lamp_xpos = np.stack(table)
        else:
            self._lamp_xpos = d.xpos[rows].copy()[None]
        self._los_box = self._free_box(ep)
        return True

    def _free_box(self, ep: Episode) -> tuple[float, float] | None:
        """(half, floor z + 1 mm) when every line of sight from a robot centre inside the open
        square |x|, |y| < half (above that height) to a lamp is free: the arena's group-0
        geoms are one horizontal floor plane and axis-aligned boxes outside the square (its
        walls; no obstacles), and every lamp, at every step, lies inside it above the floor.
        A segment between two points of that convex box meets none of them, and what the ray
        meets beyond the lamp is farther than the lamp: the cast would say "visible". None
        when that does not hold (obstacles): every line of sight is cast."""
        m = self.model
        half = float(self.spec.layout.half) - 1e-6
        z0 = floor_plane(m)
        if z0 is None:
            return None
        floor = z0 + 1e-3
        for g in np.flatnonzero(m.geom_group == 0):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            if (m.geom_type[g] != mujoco.mjtGeom.mjGEOM_BOX
                    or not np.array_equal(m.geom_quat[g], [1, 0, 0, 0])):
                return None
            lo = self._ray_data.geom_xpos[g] - m.geom_size[g]
            hi = self._ray_data.geom_xpos[g] + m.geom_size[g]
            if not (lo[0] >= half or hi[0] <= -half or lo[1] >= half or hi[1] <= -half):
                return None  # reaches into the square: an obstacle
        lamps = self._lamp_xpos[:, ep.sensors._lamp_idx].reshape(-1, 3)
        if not ((np.abs(lamps[:, :2]) < half - 1e-3).all() and (lamps[:, 2] > floor).all()):
            return None
        return half, floor

    def _batch_rows(self, rows: int) -> None:
        """A Batch of at least `rows` simulations (one thread: a worker process is one core),
        made or grown keeping the rows in use, and its live arrays."""
        old = self._bt
        if old is not None and old.nsim >= rows:
            return
        n = max(rows, self.capacity)
        self._bt = b = mujoco.batch.Batch(self.model, nsim=n, nthread=1)
        if old is not None:
            b.state[:old.nsim] = old.state
            b.warning[:old.nsim] = old.warning
        self._bstate, self._bwarn = b.state, b.warning
        self._bctrl, self._bqpos = b.bind("ctrl"), b.bind("qpos")
        # flat memoryviews of the state rows and warnings: scalar access at a third of numpy's
        self._bsmv = memoryview(b.state.reshape(-1))
        self._bwmv = memoryview(b.warning.reshape(-1))
        self._bctrl_at = b._component(mujoco.mjtState.mjSTATE_CTRL)[0]
        self._bqpos_at = b._component(mujoco.mjtState.mjSTATE_QPOS)[0]
        self._bsensor = b.bind("sensordata")[:, self.episode.sensors._ray_slice]
        lamp = self.episode.lamp_mocap
        self._bmocap = b.bind("mocap_pos")[:, lamp] if lamp >= 0 else None
        if self.sense_light:  # the kinematics light sensing reads (copied after each call)
            self._bsites, self._bxmat = b.bind("site_xpos"), b.bind("site_xmat")
        self._bflags = b.expand("opt.disableflags")  # sensors on for the sensing substep
        self._bflag_on = int(self._sensing.opt.disableflags)
        self._bflag_off = int(self.model.opt.disableflags)
        self._own = mujoco.MjData(self.model)  # the last substeps outside the safe cells
        self._own_wmv = memoryview(self._own.warning.number)
        self._loop = None

    def _to_batch(self, act: list[int]) -> None:
        """Put the episodes' states in the batch's rows: all of them when they were in their
        MjData, else those of the slots just loaded. Warnings start at 0 (as after a reset;
        an active episode never has any: the step that raises one ends it)."""
        rows = self._fresh if self._in_batch else act
        if rows:
            self._batch_rows(len(self.slots))
            m, slots, state = self.model, self.slots, self._bstate
            for i in rows:
                mujoco.mj_getState(m, slots[i].data, state[i], mujoco.mjtState.mjSTATE_INTEGRATION)
                self._bwarn[i] = 0
        if not self._in_batch:
            self._in_batch, self._loop = True, None
        self._fresh.clear()

    def _to_loop(self, act: list[int]) -> None:
        """Put the episodes' states back in their MjData (few episodes left: the loop costs
        less per robot than the Batch's fixed cost per call)."""
        if self._in_batch:
            fresh = set(self._fresh)
            for i in act:
                if i not in fresh:
                    self._pull(i, self.slots[i])
            self._in_batch, self._loop = False, None
        self._fresh.clear()

    def _robot_root(self) -> int:
        """The body that carries the robot's free joint (its position is qpos[adr:adr+3])."""
        ep = self.episode
        for j in range(self.model.njnt):
            if int(self.model.jnt_qposadr[j]) == ep.qpos_adr:
                return int(self.model.jnt_bodyid[j])
        raise ValueError("the robot has no free joint")

    # -- batch arrays ------------------------------------------------------------------------
    def _resize(self, rows: int, width_non: int) -> None:
        """Batch arrays for `rows` slots and networks of up to `width_non` non-input neurons,
        keeping what the slots in use hold (rare: a new slot or a bigger network)."""
        n_in = self.n_in
        old = getattr(self, "_S", None)
        arrays = {
            "_S": np.zeros((rows, 1 + n_in + width_non)),  # rows [1, inputs, outputs, hidden]
            "_A": np.zeros((rows, width_non)),  # activations of the non-input neurons
            "_prox": np.zeros((rows, N_SENSORS)),
            "_light": np.full((rows, N_SENSORS), LIGHT_DARK),
            "_t": np.zeros(rows, dtype=np.int64),
            "_on": np.zeros(rows, dtype=np.int64),  # 1 while a slot runs an episode
            "_fitness": np.zeros(rows),
            "_rays": np.zeros((rows, self.episode.sensors.n_rays)),
            # the last latency + 1 readings of each slot, at index t % (latency + 1)
            "_hprox": np.zeros((rows, self._latency + 1, N_SENSORS)),
            "_hlight": np.full((rows, self._latency + 1, N_SENSORS), LIGHT_DARK),
            "_cmd": np.zeros((rows, 2)),  # wheel commands of the last step (motion noise in)
            # the lagged order's light sensing: each row's sites and site frames at p(t), and
            # the motor signals of step t - 1, whose light reward waits for p(t)'s readings
            "_lsites": np.zeros((rows, *self._site_shape)),
            "_lxmat": np.zeros((rows, *self._xmat_shape)),
            "_mprev": np.zeros((rows, 2)),
            # the obstacle fitness variants' motor signals of the last W steps (window_mean)
            "_ring": np.zeros((rows, self._ofit.window if self._ofit.windowed else 1, 2)),
        }
        arrays["_S"][:, 0] = 1.0
        if old is not None:
            for name, new in arrays.items():
                prev = getattr(self, name)
                r = min(rows, prev.shape[0])
                if new.ndim == 1:
                    new[:r] = prev[:r]
                else:
                    c = min(new.shape[1], prev.shape[1])
                    new[:r, :c] = prev[:r, :c]
        for name, new in arrays.items():
            setattr(self, name, new)
        for i, slot in enumerate(self.slots):
            self._bind(slot, i)
        self._nets = self._loop = None

    def _bind(self, s: _Slot, i: int) -> None:
        s.x = self._S[i, :s.n1]
        s.a = self._A[i, :s.nn]

    def _new_slot(self) -> int:
        self.slots.append(_Slot(self))
        self._ray_views = [s.rays for s in self.slots]
        self._resize(len(self.slots), self._A.shape[1])
        return len(self.slots) - 1

    # -- per-seed tables -----------------------------------------------------------------
    def _seed_tables(self, seed: int) -> tuple:
        """Start pose and noise gains of the first episode of `ens3_mj.load(task, seed)` (the
        episode seed is `episode_seed(seed)`), computed once per seed."""
        if seed not in self._tables:
            if len(self._tables) >= 4:
                in_use = {s.job.seed for s in self.slots if s.job is not None}
                for k in [k for k in self._tables if k not in in_use]:
                    del self._tables[k]
                    self._motor.pop(k, None)
                    self._motor_gain.pop(k, None)
                    self._motor_rows.pop(k, None)
            draws = self.episode.draws(episode_seed(seed))
            lv = self.episode.levels
            tables = self.episode.prox_tables(draws)  # the IR model's per-step gain, offset
            gain, offset = tables if tables is not None else (None, None)
            lgain = light_noise(draws.light_noise, lv) if draws.light_noise is not None else None
            self._tables[seed] = (draws.start_pose, gain, offset, lgain)
            self._motor[seed] = mn = draws.motor_noise
            # motor_commands' gains gL, gR, gw of every step, computed once (same expressions)
            lvl = self.episode.motor_level
            self._motor_gain[seed] = g = None if mn is None else np.stack(
                (1.0 + lvl * mn[:, 0], 1.0 + lvl * mn[:, 1], 1.0 + 0.5 * lvl * mn[:, 2]), axis=1)
            self._motor_rows[seed] = None if g is None else g.tolist()  # the same floats
        return self._tables[seed]

    # -- feeding -------------------------------------------------------------------------
    def submit(self, key: Hashable, genome: Genome, seed: int, trace: bool = False) -> None:
        """Queue one episode of `genome` from the first episode of `ens3_mj.load(task, seed)`."""
        self.pending.append(_Job(key, genome, int(seed), bool(trace)))

    @property
    def busy(self) -> bool:
        return bool(self.active or self.pending)

    def run(self, genomes: Sequence[Genome], seed: int | Sequence[int], trace: bool = False,
            progress: Callable[[int], None] | None = None) -> list[RolloutResult]:
        """Evaluate `genomes` on seed `seed` (one for all, or one per genome); results in the
        order of `genomes`."""
        for i, (g, s) in enumerate(zip(genomes, per_genome(seed, len(genomes)), strict=True)):
            self.submit(i, g, s, trace)
        return self.drain(len(genomes), progress)

    def drain(self, n: int, progress: Callable[[int], None] | None = None
              ) -> list[RolloutResult]:
        """Step until every submitted episode has ended; results by key 0..n-1; `progress`
        is called with the number of episodes each step ended."""
        out: list[RolloutResult | None] = [None] * n
        while self.busy:
            done = self.step()
            for key, res in done:
                out[key] = res  # type: ignore[index]
            if done and progress is not None:
                progress(len(done))
        return out  # type: ignore[return-value]

    def _fill(self) -> None:
        if not self.pending:
            return
        while self.pending and (self.free or len(self.slots) < self.capacity):
            i = self.free.pop() if self.free else self._new_slot()
            try:
                self._load(i, self.pending.popleft())
            except BaseException:
                self.free.append(i)  # e.g. a genome that does not fit the task
                raise
        self.active.sort()
        self._update_width()

    def _load(self, i: int, job: _Job) -> None:
        """Start `job` on slot `i`: network, reset, start pose, first readings."""
        s = self.slots[i]
        net = Network(job.genome)
        # [theta | W], the very matrix Network.step multiplies with [1, o(t)]
        s.wb = np.ascontiguousarray(np.concatenate((net.theta[:, None], net.W), axis=1))
        s.nn = net.n_neurons - net.n_inputs
        s.n1 = net.n_neurons + 1
        if net.n_inputs != self.n_in or net.n_outputs != 2:
            raise ValueError(f"genome has {net.n_inputs} inputs and {net.n_outputs} outputs; "
                             f"task {self.spec.name} needs {self.n_in} and 2")
        if s.nn > self._A.shape[1]:
            self._resize(len(self.slots), s.nn)
        self._S[i, 1:] = 0.0
        self._bind(s, i)
        pose, gain, offset, lgain = self._seed_tables(job.seed)
        d, ep = s.data, self.episode
        mujoco.mj_resetData(self.model, d)
        ep.start(d, pose)
        ep.sensors.read_rays(d)
        readings = ep.ir.readings
        if gain is not None:
            self._prox[i] = readings(s.rays[None], gain[0][None], offset[0][None])[0]
        else:
            self._prox[i] = readings(s.rays[None])[0]
        if self.sense_light:
            lg = lgain[0][None] if lgain is not None else None
            self._light[i] = ep.sensors.light_batch([d], s.sites[None], s.xmat[None],
                                                    s.lamps[None], lg)[0]
        else:
            self._light[i] = LIGHT_DARK
        self._hprox[i] = self._prox[i]  # before the first step, every "old" reading is this one
        self._hlight[i] = self._light[i]
        self._t[i] = 0
        self._on[i] = 1
        self._fitness[i] = 0.0
        self._ring[i] = 0.0
        self._seeds[job.seed] = self._seeds.get(job.seed, 0) + 1
        s.job, s.collided, s.failed, s.start_pose = job, False, False, pose
        s.fail_at = -1
        s.gains = self._motor_rows[job.seed]
        s.deadline = self._clock + self.spec.steps
        self._deadline.setdefault(s.deadline, []).append(i)
        self._starts[s.deadline] = self._starts.get(s.deadline, 0) + 1
        s.rec = None
        self._fresh.append(i)
        if job.trace:
            self._tracing += 1
            s.rec = {"pose": [ep.pose(d)], "proximity": [self._prox[i].copy()],
                     "light": [self._light[i].copy()], "motors": [], "reward": [],
                     "lamps": [ep.lamp_positions(d)], "odometry": [ep.odometry(d)],
                     "wheel_ctrl": []}
            ir = ep.draw_ir(episode_seed(job.seed))  # the episode's drawn IR sensors, (1, 8)
            s.rec.update(ir_gain=[ir.gain], ir_floor=[ir.floor])
        self.active.append(i)

    # -- one control step of every active episode --------------------------------------------
    def step(self) -> list[tuple[Hashable, RolloutResult]]:
        """Advance every active episode one control step; return the episodes that ended."""
        self._fill()
        act = self.active
        if not act:
            return []
        if self._lagged:
            bmin = min(BATCH_MIN, LIGHT_BATCH_MIN) if self.sense_light else BATCH_MIN
            if self._batched and len(act) >= (bmin * 3 // 4 if self._in_batch else bmin):
                self._to_batch(act)
                return self._step_lagged(act)
            self._to_loop(act)
            return self._step_lagged_loop(act)
        return self._step_split(act)

    def _obstacle_reward(self, motors: np.ndarray, before: np.ndarray) -> np.ndarray:
        """This step's obstacle reward of every row (self._t already advanced): F1, or a
        variant whose turning term reads the rows' motor rings (Episode.sense's numbers);
        `before`: the proximity readings the step began with."""
        f = self._ofit
        if not f.windowed:
            return step_reward(False, (), motors, self._light)
        t = self._t
        self._ring[np.arange(len(t)), (t - 1) % f.window] = motors
        mean = window_mean(self._ring, np.clip(t, 1, f.window))
        return obstacle_reward(f, motors, mean, before)

    def _network(self, act: list[int]) -> None:
        """One step of every active network: the batch's inputs, then W @ [1, o] per network
        (the very product Network.step computes), then tanh of the batch's activations."""
        S = self._S
        col = 1
        prox, light = self._observed()
        for group in self.spec.inputs:
            if group == "proximity":
                np.divide(prox, PROX_MAX, out=S[:, col:col + N_SENSORS])
            elif group == "light":
                x = (LIGHT_DARK - light) / (LIGHT_DARK - LIGHT_BRIGHT)
                np.clip(x, 0.0, 1.0, out=S[:, col:col + N_SENSORS])
            else:  # constant: one input at 1.0
                S[:, col] = 1.0
                col += 1
                continue
            col += N_SENSORS
        nets = self._nets
        if nets is None:
            slots = self.slots
            self._nets = nets = [(slots[i].wb, slots[i].x, slots[i].a) for i in act]
        dot = _dot
        for wb, x, a in nets:
            dot(wb, x, a)
        w = self._width
        c0 = 1 + self.n_in
        np.tanh(self._A[:, :w], out=S[:, c0:c0 + w])

    def _finish(self, act: list[int], finish: list[int]) -> list[tuple[Hashable, RolloutResult]]:
        """The results of the slots `finish` (sorted) whose episodes ended this step; their
        slots are freed and the active list shrinks."""
        done: list[tuple[Hashable, RolloutResult]] = []
        for i in finish:
            s = self.slots[i]
            if s.job is None:
                continue
            done.append((s.job.key, self._result(s, i)))
            self._release(s, i)
            self.free.append(i)
        gone = set(finish)
        self.active = [i for i in act if i not in gone]
        self._update_width()
        return done

    def _release(self, s: _Slot, i: int) -> None:
        """Free slot `i` (`s`) of a finished episode."""
        seed = s.job.seed
        n = self._seeds[seed] - 1
        if n:
            self._seeds[seed] = n
        else:
            del self._seeds[seed]
        left = self._starts.pop(s.deadline) - 1
        if left:
            self._starts[s.deadline] = left
        ends = self._deadline.get(s.deadline)
        if ends is not None and i in ends:
            ends.remove(i)
        if s.rec is not None:
            self._tracing -= 1
        s.job, s.rec = None, None
        self._t[i] = 0
        self._on[i] = 0

    def _update_width(self) -> None:
        """Widest network among the active slots: tanh runs over that many columns only."""
        self._width = max((self.slots[i].nn for i in self.active), default=1)
        self._nets = None  # the active slots' (wb, x, a), rebuilt by the next _network
        self._loop = None  # and their (i, slot, data and views), by the next _step_lagged

    def _common_t(self) -> int | None:
        """The step t of every active slot when they all started together (a generation's
        batch does), else None: per-step tables are then one row for all, and the batch code
        indexes with a scalar (the same numbers: idle rows are never read)."""
        if len(self._starts) != 1:
            return None
        return self._clock - (next(iter(self._starts)) - self.spec.steps)

    def _observed(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, 8) proximity and light readings the networks act on: `latency` steps old.
        In the lagged order with a latency of 1 these are the last readings computed (those of
        p(t - 1), or the reset's for t = 0), so no history is kept."""
        if not self._latency or (self._latency == 1 and self._lagged):
            return self._prox, self._light
        tc = self._common_t()
        if tc is not None:
            k = (tc - self._latency) % (self._latency + 1)
            return self._hprox[:, k], self._hlight[:, k]
        rows = np.arange(len(self.slots))
        k = (self._t - self._latency) % (self._latency + 1)
        return self._hprox[rows, k], self._hlight[rows, k]

    def _light_gain(self, act: list[int], ta: np.ndarray) -> np.ndarray | None:
        """(len(act), 8) light-noise gains of the rows `act` at their step indices `ta` (each
        row's own seed), or None without noise."""
        if not self.noise:
            return None
        if len(self._seeds) == 1:  # one seed for all: one table
            lgain = self._tables[next(iter(self._seeds))][3]
            return None if lgain is None else lgain[ta]
        slots = self.slots
        return np.stack([self._tables[slots[i].job.seed][3][ti]
                         for i, ti in zip(act, ta.tolist(), strict=True)])

    def _remember(self, history: np.ndarray, values: np.ndarray, t: np.ndarray,
                  tc: int | None) -> None:
        """The readings of pose index t into the history the networks read `latency` steps
        later (with a latency of 1 the next network reads the last readings themselves)."""
        if self._latency == 1:
            return
        if tc is not None:
            history[:, tc % (self._latency + 1)] = values
        else:
            history[np.arange(len(self.slots)), t % (self._latency + 1)] = values

    def _prox_mixed(self, act: list[int], t: np.ndarray | None = None) -> np.ndarray:
        """The readings of a batch that runs several seeds (K episodes per evaluation, a
        validation set): one call per seed on its rows (readings are elementwise per row, so
        a subset gives the same bits); idle rows read 0 (never used)."""
        readings = self.episode.ir.readings
        out = np.zeros((len(self.slots), N_SENSORS))
        t = self._t if t is None else t
        slots = self.slots
        groups: dict[int, list[int]] = {}
        for i in act:
            groups.setdefault(slots[i].job.seed, []).append(i)
        for seed, rows in groups.items():
            _, gain, offset, _ = self._tables[seed]
            r = np.array(rows)
            if gain is None:
                out[r] = readings(self._rays[r])
            else:
                tt = t[r]
                out[r] = readings(self._rays[r], gain[tt], offset[tt])
        return out

    def _record(self, s: _Slot, i: int, motors: np.ndarray, reward: float,
                prox: bool = True, light: np.ndarray | None = None) -> None:
        ep, d, rec = self.episode, s.data, s.rec
        rec["pose"].append(ep.pose(d))
        if prox:
            rec["proximity"].append(self._prox[i].copy())
        rec["light"].append(self._light[i].copy() if light is None else light)
        rec["motors"].append(motors.copy())
        rec["reward"].append(reward)
        rec["lamps"].append(ep.lamp_positions(d))
        rec["odometry"].append(ep.odometry(d))
        rec["wheel_ctrl"].append(self._cmd[i].copy())

    def _result(self, s: _Slot, i: int) -> RolloutResult:
        steps = int(self._t[i]) if s.fail_at < 0 else s.fail_at
        if s.failed or not math.isfinite(self._fitness[i]):
            return RolloutResult(worst_fitness(self.spec), steps, s.collided, True, s.start_pose)
        res = RolloutResult(float(self._fitness[i]), steps, s.collided, False, s.start_pose)
        if s.rec is not None:
            res.trace = {k: np.asarray(v, dtype=float) for k, v in s.rec.items()}
        return res
