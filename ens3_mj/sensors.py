"""Khepera IR proximity and ambient-light sensing, computed with MuJoCo ray casts.

MuJoCo has no IR-reflection or light sensor, so both are computed here from the sensor sites of
`models/khepera.xml` and `mj_ray` / `mj_multiRay`. The same code serves the dm_control task and
the fast evaluator, which is what makes their readings identical.

Proximity (`robot.ir_model`, the IR models section below; rays are MuJoCo rangefinders on the
chassis, so the robot's own body is excluded and the casting runs in C, once per control step):
  * measured (default): a fan of 5 rays at 0, +-20, +-40 degrees, 100 mm range; a ray hitting
    at d gives w(phi) * R(d), R fitted to 24 measured Khepera II curves (ens3_mj.irdata),
    w(phi) = cos(1.5 phi); the strongest ray counts; then the episode's per-sensor gain and
    floor (drawn from the measured spread) and per-reading noise, rounded, clipped 0..1023;
  * roadnarrows (the earlier default, docs/reference/khepera.md section 3): the same fan over
    120 mm through the RoadNarrows default table (1023 at <= 8 mm ... 80 at 100 mm, tapering
    to 0 at 120 mm), multiplicative uniform +-10 % and a uniform 0..10 noise floor;
  * ksim (the paper's simulator; docs/sensors.md): 3 rays x 5 samples, the sum of the rays'
    values, <7 -> Rnd(7), +-10 %; 9 casts per sensor, 58 mm range.
Ambient light (manual's 50 W lamp table, same section; docs/light.md has the derivation):
  * each lamp darkens the 500 "dark" reading by D(d) * a: D is the table's 500 - reading,
    interpolated linearly for 75..900 mm (425 at 75 mm ... 50 at 900 mm) and 45000 / d(mm)
    beyond; the angular response a = min(1, cos(e) * c(phi) + sin(e)) adds two paths by the
    light's elevation e above the sensor's horizontal plane: the part arriving sideways,
    cos(e), meets KSim's azimuth cone c(phi) = cos(1.5 phi) for phi < 60 degrees off the
    optical axis (0 beyond); the part arriving from above, sin(e) (Lambert's cosine law on a
    horizontal surface: the lit floor and top the receiver sees), reaches every sensor; the
    sum is capped at the on-axis response. In-plane on axis (e = 0, phi = 0) and straight
    overhead (e = 90 degrees) a = 1: the table holds in both geometries (it was measured with
    the lamp above the robot), and a lamp in the arena reads brighter the closer it is (no
    dark ring around the bulb);
  * a lamp is occluded when the line of sight from the robot's centre to it hits an arena
    geom (walls, obstacles; geom group 0) first;
  * the reading is max(50, 500 - sum over lamps), times uniform +-5 % noise, rounded.

Two implementations, bit-identical by test: tests/oracle_sensors.py holds the plain reference
(one robot, written like the model above; used only by the tests), and
`IrModel.readings` / `light_readings` compute the same numbers for a batch of robots at once
with elementwise numpy operations in the same order (elementwise IEEE arithmetic does not
depend on the array shape). `Episode` and the lockstep evaluator both use the batch form, so
the composer task and the evaluator share one code path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

try:  # numpy >= 2
    from numpy._core.multiarray import interp as _interp
    from numpy._core.umath import clip as _clip
except ImportError:
    try:  # numpy 1.26
        from numpy.core.multiarray import interp as _interp
        from numpy.core.umath import clip as _clip
    except ImportError:  # a numpy that moved them: the public functions (the same numbers)
        def _interp(x, xp, fp, left=None, right=None):  # type: ignore[misc]
            return np.interp(x, xp, fp, left=left, right=right)

        def _clip(a, lo, hi, out=None):  # type: ignore[misc]
            return np.clip(a, lo, hi, out=out)
# `_interp` and `_clip` are the C functions np.interp and np.clip end in (float64 arrays and
# scalar bounds: the same call, so the same numbers). Their Python wrappers cost more than the
# work in the batch readings, whose code and arrays are cold in the cache after a batch's
# physics (BENCHMARKS.md, issue 13).

from .defaults import default

N_SENSORS = 8
PROX_MAX = 1023.0
LIGHT_DARK = 500.0
LIGHT_BRIGHT = 50.0

# RoadNarrows default proximity calibration (white paper), distance in mm -> reading.
PROX_TABLE_MM = np.array([0.0, 8.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0,
                          120.0])
PROX_TABLE_READING = np.array([1023.0, 1023.0, 1000.0, 450.0, 275.0, 190.0, 150.0, 125.0, 110.0,
                               100.0, 90.0, 80.0, 0.0])
PROX_RANGE = 0.120  # m: beyond this a ray sees nothing
FAN_DEG = np.array([0.0, -20.0, 20.0, -40.0, 40.0])  # ray angles about the optical axis
ACCEPTANCE_DEG = 60.0  # angular sensitivity falls to zero here, for both modalities

# RoadNarrows default ambient calibration (50 W lamp), distance in mm -> reading.
LIGHT_TABLE_MM = np.array([0.0, 75.0, 100.0, 200.0, 400.0, 550.0, 750.0, 900.0])
LIGHT_TABLE_READING = np.array([50.0, 75.0, 100.0, 250.0, 375.0, 400.0, 425.0, 450.0])
LIGHT_FAR_CONST = 45000.0  # darkening = 45000 / d[mm] beyond 900 mm (continuous at 900 mm)

ARENA_GROUP = np.array([1, 0, 0, 0, 0, 0], dtype=np.uint8)  # rays see geom group 0 only
FAN_WEIGHT = np.cos(1.5 * np.radians(FAN_DEG))  # angular sensitivity of each fan ray
N_RAYS = N_SENSORS * len(FAN_DEG)


def light_darkening(distance_m: np.ndarray | float) -> np.ndarray:
    """How far one on-axis lamp at `distance_m` pulls the 500 'dark' reading down."""
    d_mm = np.maximum(np.asarray(distance_m, dtype=float) * 1000.0, 1e-9)
    near = LIGHT_DARK - np.interp(d_mm, LIGHT_TABLE_MM, LIGHT_TABLE_READING)
    return np.where(d_mm <= LIGHT_TABLE_MM[-1], near, LIGHT_FAR_CONST / d_mm)


def light_angle_gain(v: np.ndarray, dist: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Angular response a = min(1, cos(e) c(phi) + sin(e)) of sensors with horizontal optical axes
    `axis` (..., 3) to lamps at offsets `v` (..., 3), `dist` = |v| (see the module docstring).

    Elementwise, so the reference and the batch code give the same numbers.
    """
    vz = v[..., 2]
    hx, hy = v[..., 0], v[..., 1]
    hlen = np.sqrt(hx * hx + hy * hy)
    cos_phi = (hx * axis[..., 0] + hy * axis[..., 1]) / np.maximum(hlen, 1e-12)
    side = (hlen / dist) * _angular_sensitivity(cos_phi)
    return np.minimum(side + np.maximum(vz, 0.0) / dist, 1.0)


def _noise_default(name: str) -> Any:
    """A dataclass default factory: robot.noise.`name` of tasks/_defaults.yaml."""
    return field(default_factory=lambda: float(default(f"robot.noise.{name}")))


@dataclass(frozen=True)
class NoiseLevels:
    """Sensor noise levels; the defaults are tasks/_defaults.yaml's robot.noise."""

    proximity: float = _noise_default("proximity")  # multiplicative, uniform +-
    proximity_floor: float = _noise_default("proximity_floor")  # additive, uniform 0..floor
    light: float = _noise_default("light")  # multiplicative, uniform +-


def _name_ids(model: mujoco.MjModel, objtype: mujoco.mjtObj, names: list[str]) -> np.ndarray:
    ids = [mujoco.mj_name2id(model, objtype, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"model has no {objtype.name[6:].lower()} named {missing}")
    return np.array(ids, dtype=int)


class SensorSuite:
    """The 8 proximity and 8 light sensors of one Khepera in a compiled model.

    The proximity rays are MuJoCo rangefinders (one per fan ray, added by `robot.Khepera`), so
    the ray casting runs in C. The model disables sensors during `mj_step`
    (`<flag sensor="disable"/>`); `read_rays` computes them once per control step instead.
    """

    def __init__(self, model: mujoco.MjModel, prefix: str = "khepera/",
                 lamp_bodies: list[str] | None = None) -> None:
        self.model = model
        self.ls_sites = _name_ids(model, mujoco.mjtObj.mjOBJ_SITE,
                                  [f"{prefix}ls{i}" for i in range(N_SENSORS)])
        self.centre = int(_name_ids(model, mujoco.mjtObj.mjOBJ_SITE, [f"{prefix}centre"])[0])
        self.body = int(_name_ids(model, mujoco.mjtObj.mjOBJ_BODY, [f"{prefix}khepera"])[0])
        self.lamps = _name_ids(model, mujoco.mjtObj.mjOBJ_BODY, list(lamp_bodies or []))
        self.rays_per_sensor = k_rays = _count_rays(model, prefix)
        rays = _name_ids(model, mujoco.mjtObj.mjOBJ_SENSOR,
                         [ray_name(prefix, s, k) for s in range(N_SENSORS)
                          for k in range(k_rays)])
        self.n_rays = len(rays)
        adr = model.sensor_adr[rays]
        if not np.array_equal(adr, adr[0] + np.arange(len(rays))):
            raise ValueError("proximity rangefinders must be consecutive in sensordata")
        self._ray_slice = slice(int(adr[0]), int(adr[0]) + len(rays))
        self._fan_weight = np.cos(1.5 * np.radians(FAN_DEG))
        self._hit = np.zeros(1, dtype=np.int32)
        self._sensor_flag = int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
        # rows of site_xpos / site_xmat / xpos that light sensing reads, as one slice each
        sites = [self.centre, *self.ls_sites.tolist()]
        self._site_rows = slice(min(sites), max(sites) + 1)
        self._centre_row = self.centre - min(sites)
        self._ls_rows = _as_slice(self.ls_sites - min(sites))
        self._xmat_rows = slice(int(self.ls_sites.min()), int(self.ls_sites.max()) + 1)
        self._axis_rows = _as_slice(self.ls_sites - int(self.ls_sites.min()))
        lamps = self.lamps.tolist() or [0]
        self._lamp_rows = slice(min(lamps), max(lamps) + 1)
        self._lamp_idx = _as_slice(self.lamps - min(lamps))

    def read_rays(self, data: mujoco.MjData) -> None:
        """Evaluate the position-stage sensors (rangefinders) at the current kinematics."""
        opt = self.model.opt
        flags = opt.disableflags
        opt.disableflags = flags & ~self._sensor_flag
        mujoco.mj_sensorPos(self.model, data)
        opt.disableflags = flags

    def views(self, data: mujoco.MjData) -> DataViews:
        """Numpy views of the arrays of `data` that sensing reads (taken once per MjData)."""
        return DataViews(data.sensordata[self._ray_slice], data.site_xpos[self._site_rows],
                         data.site_xmat[self._xmat_rows], data.xpos[self._lamp_rows])

    def lamp_visible(self, data: mujoco.MjData, centre: np.ndarray, unit: np.ndarray,
                     length: float) -> bool:
        """Whether the line of sight from `centre` along `unit` reaches a lamp `length` away."""
        hit = mujoco.mj_ray(self.model, data, centre, unit, ARENA_GROUP, 1, self.body, self._hit)
        return not 0.0 <= hit < length

    def light_batch(self, datas: list[mujoco.MjData], sites: np.ndarray, xmat: np.ndarray,
                    lamps: np.ndarray, gain: np.ndarray | None,
                    clear: np.ndarray | None = None) -> np.ndarray:
        """(B, 8) light readings of B robots from their gathered `DataViews` rows.

        `sites` (B, n, 3) stacks `DataViews.sites`, `xmat` (B, 8, 9) `DataViews.xmat`, `lamps`
        (B, m, 3) `DataViews.lamps`; `gain` is (B, 8) from `light_noise`, or None. `clear`
        (B,) marks rows whose lines of sight the caller knows are free (no ray is cast for
        them: what the cast would say, see `Lockstep._los_box`).
        """
        n = len(datas)
        if not len(self.lamps):
            return light_readings(np.zeros((n, N_SENSORS, 3)), np.zeros((n, N_SENSORS, 3)),
                                  np.zeros((n, 0, 3)), np.zeros((n, 0), dtype=bool), gain)
        centre = sites[:, self._centre_row]
        pos = sites[:, self._ls_rows]
        axis = xmat[:, self._axis_rows, 0::3]  # site x axes in world frame (xmat 0, 3, 6)
        targets = lamps[:, self._lamp_idx]
        los = targets - centre[:, None, :]
        los_len = np.sqrt(dot3(los, los))
        unit = los / los_len[..., None]
        ll = los_len.tolist()
        ray, m, body, hit = mujoco.mj_ray, self.model, self.body, self._hit
        free = [False] * n if clear is None else clear.tolist()
        visible = [[True] * len(us) if ok else
                   [not 0.0 <= ray(m, data, c, u, ARENA_GROUP, 1, body, hit) < length
                    for u, length in zip(us, lens, strict=True)]
                   for data, c, us, lens, ok in zip(datas, centre, unit, ll, free, strict=True)]
        return light_readings(pos, axis, targets, np.array(visible, dtype=bool), gain)

    def ray_distances(self, data: mujoco.MjData) -> np.ndarray:
        """(8, nray) hit distances in m from the last `read_rays`; PROX_RANGE when no hit."""
        d = data.sensordata[self._ray_slice].reshape(N_SENSORS, self.rays_per_sensor)
        return np.where((d < 0.0) | (d > PROX_RANGE), PROX_RANGE, d)


@dataclass(frozen=True)
class DataViews:
    """Views into one MjData: the rangefinder distances (40,), the centre and light-sensor site
    rows of site_xpos, the light-sensor rows of site_xmat, and the lamp rows of xpos."""

    rays: np.ndarray
    sites: np.ndarray
    xmat: np.ndarray
    lamps: np.ndarray


def _count_rays(model: mujoco.MjModel, prefix: str) -> int:
    """Rangefinders per IR sensor in the model (5 for the fan, 9 for ir_model=ksim)."""
    k = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, ray_name(prefix, 0, k)) >= 0:
        k += 1
    return k


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """Consecutive indices as a slice (a view, no copy), anything else unchanged."""
    idx = np.asarray(idx)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


_ACCEPTANCE_RAD = np.radians(ACCEPTANCE_DEG)


def _angular_sensitivity(cos_angle: np.ndarray) -> np.ndarray:
    """cos(1.5 theta) inside +-60 degrees, 0 outside (KSim's acceptance law): the reference
    (tests/oracle_sensors.py) with cheaper calls, same numbers: maximum/minimum equal clip
    here (they can only differ in the sign of a zero, and arccos(-0.0) == arccos(0.0))."""
    theta = np.arccos(np.minimum(np.maximum(cos_angle, -1.0), 1.0))
    return np.where(theta < _ACCEPTANCE_RAD, np.cos(1.5 * theta), 0.0)


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sum over the last axis (length 3) of a * b, as ((x + y) + z): the order numpy's
    `(a * b).sum(axis=-1)` and BLAS `a @ b` use for 3 elements (checked by the tests)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def proximity_noise(noise: np.ndarray, levels: NoiseLevels) -> tuple[np.ndarray, np.ndarray]:
    """(gain, offset) for uniform draws `noise` (..., 2, 8): noisy = clean * gain + offset."""
    gain = 1.0 + levels.proximity * noise[..., 0, :]
    offset = levels.proximity_floor * 0.5 * (noise[..., 1, :] + 1.0)
    return gain, offset


def light_noise(noise: np.ndarray, levels: NoiseLevels) -> np.ndarray:
    """Gain for uniform draws `noise` (..., 8): noisy = clean * gain."""
    return 1.0 + levels.light * noise


def strongest_ray(lit: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """(..., 8) strongest weighted ray of each sensor's fan, from the interpolated responses
    `lit` of rays of `shape` (..., 8 * len(FAN_DEG)). A chain of maxima is the same number as
    lit.max(-1) (max is exact; no NaN or -0.0 arise here) and several times faster than a
    reduction over 5 elements."""
    lit = lit.reshape(*shape[:-1], N_SENSORS, len(FAN_DEG))
    lit *= FAN_WEIGHT
    clean = np.maximum(lit[..., 0], lit[..., 1])
    for k in range(2, len(FAN_DEG)):
        np.maximum(clean, lit[..., k], out=clean)
    return clean


def proximity_readings(rays: np.ndarray, gain: np.ndarray | None = None,
                       offset: np.ndarray | None = None) -> np.ndarray:
    """(B, 8) proximity readings from raw rangefinder distances `rays` (B, 40) in m.

    Same numbers as the reference (tests/oracle_sensors.py): a distance beyond range (or -1,
    no hit) reads 0 from the table either way (`left=0` for -1, the table's last value 0
    beyond 120 mm), so the range clamp is folded into the interpolation.
    """
    lit = _interp(rays * 1000.0, PROX_TABLE_MM, PROX_TABLE_READING, 0.0, None)
    clean = strongest_ray(lit, rays.shape)
    if gain is None:
        return np.rint(clean, out=clean)
    clean *= gain
    clean += offset
    np.rint(clean, out=clean)
    return _clip(clean, 0.0, PROX_MAX, out=clean)


def light_readings(pos: np.ndarray, axis: np.ndarray, lamps: np.ndarray, visible: np.ndarray,
                   gain: np.ndarray | None = None) -> np.ndarray:
    """(B, 8) light readings: sensor positions and optical axes (B, 8, 3), lamp positions
    (B, m, 3) and their visibility (B, m); the same arithmetic as the reference
    (tests/oracle_sensors.py)."""
    darkening = np.zeros(pos.shape[:-1])
    for k in range(lamps.shape[1]):
        v = lamps[:, k, None, :] - pos
        dist = np.sqrt(dot3(v, v))
        term = light_angle_gain(v, dist, axis) * light_darkening(dist)
        darkening += np.where(visible[:, k, None], term, 0.0)  # + 0.0 is exact: terms >= 0
    clean = np.maximum(LIGHT_BRIGHT, LIGHT_DARK - darkening)
    if gain is None:
        return np.rint(clean, out=clean)
    clean *= gain
    return np.rint(clean, out=clean)


def ray_name(prefix: str, sensor: int, ray: int) -> str:
    return f"{prefix}ir{sensor}_ray{ray}"


def scale_proximity(reading: np.ndarray) -> np.ndarray:
    """Network input for proximity: reading / 1023, in [0, 1] (1 = touching)."""
    return np.asarray(reading, dtype=float) / PROX_MAX


def scale_light(reading: np.ndarray) -> np.ndarray:
    """Network input for light: activity (500 - reading) / 450, in [0, 1] (1 = brightest)."""
    return np.clip((LIGHT_DARK - np.asarray(reading, dtype=float)) / (LIGHT_DARK - LIGHT_BRIGHT),
                   0.0, 1.0)


# -- IR proximity models (robot.ir_model) -------------------------------------------------------
#
# Three models of the same 8 rangefinder-based sensors; each says which rays it casts (angles
# about the optical axis), how far a ray counts (the numpy range clamp: rangefinder `cutoff`
# stays unset, see the stack reference 1.2), the noise-free response of the rays, and how the
# per-episode draws (`IrParams`: a gain and a floor per sensor) and the per-step uniform draws
# become a reading. Every operation is elementwise over the batch (interp, products, maxima,
# where), so the composer task (a batch of one) and the lockstep evaluator agree bit for bit.

IR_MODELS = ("measured", "roadnarrows", "ksim")

# ir_model=measured: the nominal response R(d) = A / (1 + d / D0) * exp(-d / LAM) (d in mm from
# the sensor), fitted by `ens3_mj.irdata.analyse` to the median over the 24 measured Khepera II
# curves of (reading - that curve's floor) at 0..60 mm: rms error 0.6 counts, at most 1.3.
MEASURED_A = 931.5
MEASURED_D0 = 4.95  # mm
MEASURED_LAM = 23.12  # mm
MEASURED_RANGE = 0.100  # m: R(100 mm) = 0.6 count; it is within noise (5) of the floor by 60 mm
#: Per-robot spread and per-reading noise as estimated from the same data (irdata.analyse):
#: log-floors and log-gains each = sensor term + day term (shared by the 8 sensors of one robot
#: on one day) + sensor-by-day term, Gaussian (so floors and gains are log-normal); noise as
#: standard deviations.
#: The values are tasks/_defaults.yaml's robot.ir (the one source; each commented there): floor
#: median in counts (reading at 60..90 mm, over the 24 curves), sds of the log-floors and
#: log-gains, per-reading noise sd in counts and relative.
MEASURED_IR_DEFAULTS: dict[str, float] = {k: float(v) for k, v in default("robot.ir").items()}
_MEAS_GRID_MM = np.append(np.arange(0.0, 95.0 + 1e-9, 0.25), MEASURED_RANGE * 1000.0)
_MEAS_GRID_R = np.append(MEASURED_A / (1.0 + _MEAS_GRID_MM[:-1] / MEASURED_D0)
                         * np.exp(-_MEAS_GRID_MM[:-1] / MEASURED_LAM), 0.0)
_SQRT3 = math.sqrt(3.0)  # a uniform draw in [-1, 1) times sqrt(3) has unit variance

# ir_model=ksim: the paper's simulator (reference khepera.md 5.1). Three "rays" of 5 samples in
# half-size world units (so 2 mm each) from the sensor, (lateral, forward); a sample is
# occupied when the MuJoCo ray cast towards it hits at or before it. Each KSim ray is worth the
# value of its first occupied sample; the reading is the sum of the three.
KSIM_SAMPLES = {  # ray: ((lateral, forward) in KSim units, ...), values
    0: (((-2, 2), (-4, 4), (-5, 8), (-7, 13), (-9, 20)), (1023, 800, 600, 400, 60)),
    1: (((0, 6), (0, 10), (0, 16), (0, 22), (0, 29)), (900, 750, 650, 160, 40)),
    2: (((2, 2), (4, 4), (5, 8), (7, 13), (9, 20)), (1023, 800, 600, 400, 60)),
}
KSIM_UNIT_MM = 2.0


def _ksim_geometry() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ray angles (deg, one cast per distinct sample direction) and, per sample in KSim order,
    the cast it reads, its distance (m) and its value."""
    angles: list[float] = []
    cast, dist, value = [], [], []
    for r in (1, 0, 2):  # the straight ray first: its cast is the optical axis
        for (lat, fwd), v in zip(*KSIM_SAMPLES[r], strict=True):
            phi = round(math.degrees(math.atan2(lat, fwd)), 9)
            if phi not in angles:
                angles.append(phi)
            cast.append(angles.index(phi))
            dist.append(math.hypot(lat, fwd) * KSIM_UNIT_MM / 1000.0)
            value.append(float(v))
    order = np.r_[5:10, 0:5, 10:15]  # back to KSim ray order 0, 1, 2
    return (np.array(angles), np.array(cast)[order], np.array(dist)[order],
            np.array(value)[order])


KSIM_FAN_DEG, _KSIM_CAST, _KSIM_DIST, _KSIM_VALUE = _ksim_geometry()
KSIM_RANGE = float(_KSIM_DIST.max())  # 58 mm: the straight ray's last sample


@dataclass(frozen=True)
class IrParams:
    """One drawn robot: per-sensor gain and floor (counts) of its IR proximity sensors."""

    gain: np.ndarray
    floor: np.ndarray

    def as_dict(self) -> dict[str, list[float]]:
        return {"gain": [float(g) for g in self.gain], "floor": [float(f) for f in self.floor]}


_UNIT = IrParams(np.ones(N_SENSORS), np.zeros(N_SENSORS))


class IrModel:
    """Base: the RoadNarrows table (`ir_model: roadnarrows`, the earlier default) with the
    `robot.noise` levels: +-proximity multiplicative, 0..proximity_floor additive, uniform."""

    name = "roadnarrows"
    fan_deg = FAN_DEG
    range_m = PROX_RANGE

    def __init__(self, levels: NoiseLevels = NoiseLevels(), params: dict | None = None) -> None:
        self.levels = levels

    @property
    def rays_per_sensor(self) -> int:
        return len(self.fan_deg)

    def draw_params(self, rng: np.random.Generator) -> IrParams:
        """The per-sensor parameters of one episode's robot (none here)."""
        return _UNIT

    def nominal_params(self) -> IrParams:
        return _UNIT

    def noise_tables(self, params: IrParams, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(gain, offset) per step and sensor from the uniform draws `noise` (steps, 2, 8)."""
        return proximity_noise(noise, self.levels)

    def readings(self, rays: np.ndarray, gain: np.ndarray | None = None,
                 offset: np.ndarray | None = None) -> np.ndarray:
        """(B, 8) readings from raw rangefinder distances (B, 8 * rays_per_sensor) in m;
        gain/offset (B, 8) from `noise_tables`, or None for the noise-free nominal sensor."""
        return proximity_readings(rays, gain, offset)


class MeasuredIr(IrModel):
    """`ir_model: measured`: a Khepera II as measured (ens3_mj.irdata documents the numbers).

    Ray k of a sensor contributes w_k * R(d_k) (the same fan and angular weights as the table
    model; R is tabulated every 0.25 mm and interpolated, which stays within 0.1 count of the
    formula); the strongest ray counts. Reading = clip(rint(g_s * S * (1 + rel * n1) + f_s +
    sd * n2), 0, 1023) with the episode's gain g_s and floor f_s of sensor s and per-reading
    noise n1, n2 of unit variance (uniform). Noise off: g = 1, f = floor_median, no noise.
    Not modelled: sensors 0 and 5 of the measured robot read only 650..950 at contact (other
    sensors 1020), and its readings come in steps of 4 counts.
    """

    name = "measured"
    range_m = MEASURED_RANGE

    def __init__(self, levels: NoiseLevels = NoiseLevels(), params: dict | None = None) -> None:
        super().__init__(levels)
        self.p = {**MEASURED_IR_DEFAULTS, **(params or {})}

    def draw_params(self, rng: np.random.Generator) -> IrParams:
        """Log-normal floors and gains: Gaussian sensor + day + sensor-by-day terms of their
        logarithms, the day term shared by all 8 sensors."""
        p = self.p
        z = rng.standard_normal((2, 2 * N_SENSORS + 1))
        zf, zg = z[0], z[1]
        n = N_SENSORS
        log_floor = (p["floor_sd_sensor"] * zf[:n] + p["floor_sd_day"] * zf[n]
                     + p["floor_sd_sensor_day"] * zf[n + 1:])
        log_gain = (p["gain_sd_sensor"] * zg[:n] + p["gain_sd_day"] * zg[n]
                    + p["gain_sd_sensor_day"] * zg[n + 1:])
        return IrParams(np.exp(log_gain), p["floor_median"] * np.exp(log_floor))

    def nominal_params(self) -> IrParams:
        return IrParams(np.ones(N_SENSORS), np.full(N_SENSORS, float(self.p["floor_median"])))

    def noise_tables(self, params: IrParams, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        gain = params.gain * (1.0 + self.p["noise_rel"] * _SQRT3 * noise[..., 0, :])
        offset = params.floor + self.p["noise_sd"] * _SQRT3 * noise[..., 1, :]
        return gain, offset

    def readings(self, rays: np.ndarray, gain: np.ndarray | None = None,
                 offset: np.ndarray | None = None) -> np.ndarray:
        lit = _interp(rays * 1000.0, _MEAS_GRID_MM, _MEAS_GRID_R, 0.0, 0.0)
        clean = strongest_ray(lit, rays.shape)
        if gain is None:
            clean += self.p["floor_median"]
        else:
            clean *= gain
            clean += offset
        np.rint(clean, out=clean)
        return _clip(clean, 0.0, PROX_MAX, out=clean)


class KsimIr(IrModel):
    """`ir_model: ksim`: the paper's Khepera Simulator (khepera.md 5.1), on MuJoCo ray casts.

    One cast per distinct sample direction (0, +-45, +-32.0, +-28.3, +-24.2 degrees): a sample
    is occupied when its direction's ray hits at or before the sample's distance, a KSim ray is
    worth its first occupied sample (the values fall along each ray, so that is the largest
    occupied value), the reading is the sum b0 + b1 + b2. Noise: a sum below 7 becomes Rnd(7)
    (0..6), above 1022 it is 1023, otherwise it is scaled by a uniform factor within
    +-robot.noise.proximity (KSim: +-10 %) and capped at 1023 (rounded, where KSim truncates).
    """

    name = "ksim"
    fan_deg = KSIM_FAN_DEG
    range_m = KSIM_RANGE

    def noise_tables(self, params: IrParams, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        gain = 1.0 + self.levels.proximity * noise[..., 0, :]
        rnd7 = np.minimum(np.floor((noise[..., 1, :] + 1.0) * 3.5), 6.0)
        return gain, rnd7

    def readings(self, rays: np.ndarray, gain: np.ndarray | None = None,
                 offset: np.ndarray | None = None) -> np.ndarray:
        d = rays.reshape(*rays.shape[:-1], N_SENSORS, len(self.fan_deg))[..., _KSIM_CAST]
        occupied = (d >= 0.0) & (d <= _KSIM_DIST)
        val = np.where(occupied, _KSIM_VALUE, 0.0).reshape(*d.shape[:-1], 3, 5).max(-1)
        total = val[..., 0] + val[..., 1] + val[..., 2]
        if gain is None:
            return np.minimum(total, PROX_MAX)
        scaled = np.minimum(np.rint(total * gain), PROX_MAX)
        return np.where(total < 7.0, offset, np.where(total > 1022.0, PROX_MAX, scaled))


class TwinIr(IrModel):
    """The IR sensors of one measured robot on one day (`transfer.virtual robot=measured`).

    Sensor s reads its own measured curve T_s, interpolated linearly in distance (T_s(90 mm)
    beyond 90 mm and when nothing is in range), at the effective distance min_k d_k / w_k of
    its fan (w_k = cos(1.5 phi_k): off-axis rays see an obstacle as farther away), so a flat
    wall along the axis reads exactly T_s(d). Noise on adds the measured per-reading noise
    (noise_sd counts, uniform); there is no per-episode draw: the robot is that day's robot.
    """

    name = "twin"
    range_m = MEASURED_RANGE

    def __init__(self, day: int, levels: NoiseLevels = NoiseLevels(),
                 params: dict | None = None) -> None:
        from .irdata import DISTANCES_MM, measured_curves

        super().__init__(levels)
        curves = measured_curves()
        if day not in curves:
            raise ValueError(f"no measured day {day}; measured days: {sorted(curves)}")
        self.day = day
        self.table = curves[day]
        self.table_mm = DISTANCES_MM
        self.noise_sd = {**MEASURED_IR_DEFAULTS, **(params or {})}["noise_sd"]

    def nominal_params(self) -> IrParams:
        return IrParams(np.ones(N_SENSORS), self.table[:, -1].copy())

    def draw_params(self, rng: np.random.Generator) -> IrParams:
        return self.nominal_params()

    def noise_tables(self, params: IrParams, noise: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.ones(noise.shape[:-2] + (N_SENSORS,)), self.noise_sd * _SQRT3 * noise[..., 1, :]

    def readings(self, rays: np.ndarray, gain: np.ndarray | None = None,
                 offset: np.ndarray | None = None) -> np.ndarray:
        d = rays.reshape(*rays.shape[:-1], N_SENSORS, len(FAN_DEG))
        hit = (d >= 0.0) & (d <= self.range_m)
        eff = np.where(hit, d / FAN_WEIGHT, np.inf).min(-1) * 1000.0  # (B, 8) mm
        out = np.empty_like(eff)
        for s in range(N_SENSORS):
            out[..., s] = np.interp(eff[..., s], self.table_mm, self.table[s])
        if offset is not None:
            out += offset
        np.rint(out, out=out)
        return np.clip(out, 0.0, PROX_MAX, out=out)


def make_ir_model(name: str, levels: NoiseLevels = NoiseLevels(),
                  params: dict | None = None) -> IrModel:
    """The IrModel of `robot.ir_model` (config.py validates the name and the parameters)."""
    cls = {"measured": MeasuredIr, "roadnarrows": IrModel, "ksim": KsimIr}[name]
    return cls(levels, params)


def ir_fan(name: str) -> np.ndarray:
    """Ray angles (deg about the optical axis) the rangefinders of `robot.ir_model` cast."""
    return KsimIr.fan_deg if name == "ksim" else FAN_DEG
