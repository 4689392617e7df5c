"""Khepera IR proximity and ambient-light sensing, computed with MuJoCo ray casts.

MuJoCo has no IR-reflection or light sensor, so both are computed here from the sensor sites of
`models/khepera.xml` and `mj_ray` / `mj_multiRay`. The same code serves the dm_control task and
the fast evaluator, which is what makes their readings identical.

Proximity (docs/reference/khepera.md section 3, the RoadNarrows white-paper table):
  * each sensor casts a fan of 5 rays at 0, +-20, +-40 degrees about its optical axis, over a
    range of 120 mm; the rays are MuJoCo rangefinders on the chassis (so the robot's own body
    is excluded and the casting runs in C), computed once per control step;
  * a ray hitting at distance d gives w(phi) * R(d): R is the calibration table interpolated
    linearly (1023 at <= 8 mm ... 80 at 100 mm, tapering to 0 at 120 mm) and
    w(phi) = cos(1.5 phi) the angular sensitivity (zero at +-60 degrees);
  * the reading is the strongest ray, so a flat wall facing the sensor reads exactly R(d);
  * noise: multiplicative uniform +-10 % plus a uniform 0..10 noise floor, then rounded and
    clipped to 0..1023.
Ambient light (manual's 50 W lamp table, same section):
  * each lamp darkens the 500 "dark" reading by D(d) * a(theta): D is the table's 500 - reading,
    interpolated linearly for 75..900 mm (425 at 75 mm ... 50 at 900 mm) and 45000 / d(mm)
    beyond; a(theta) = cos(1.5 theta) for an angle theta off the optical axis below 60 degrees;
  * a lamp is occluded when the line of sight from the robot's centre to it hits an arena
    geom (walls, obstacles; geom group 0) first;
  * the reading is max(50, 500 - sum over lamps), times uniform +-5 % noise, rounded.

Two implementations, bit-identical by test: `SensorSuite.proximity` / `SensorSuite.light` are the
plain reference (one robot, written like the model above), and `proximity_readings` /
`light_readings` compute the same numbers for a batch of robots at once with the same
elementwise numpy operations in the same order (elementwise IEEE arithmetic does not depend on
the array shape). `Episode` and the lockstep evaluator both use the batch form, so the composer
task and the evaluator share one code path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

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


def proximity_response(distance_m: np.ndarray | float) -> np.ndarray:
    """Reading of a sensor facing a flat white wall at `distance_m` (no noise)."""
    d_mm = np.asarray(distance_m, dtype=float) * 1000.0
    return np.interp(d_mm, PROX_TABLE_MM, PROX_TABLE_READING, right=0.0)


def light_darkening(distance_m: np.ndarray | float) -> np.ndarray:
    """How far one on-axis lamp at `distance_m` pulls the 500 'dark' reading down."""
    d_mm = np.maximum(np.asarray(distance_m, dtype=float) * 1000.0, 1e-9)
    near = LIGHT_DARK - np.interp(d_mm, LIGHT_TABLE_MM, LIGHT_TABLE_READING)
    return np.where(d_mm <= LIGHT_TABLE_MM[-1], near, LIGHT_FAR_CONST / d_mm)


def angular_sensitivity(cos_angle: np.ndarray) -> np.ndarray:
    """cos(1.5 theta) inside +-60 degrees, 0 outside (KSim's acceptance law)."""
    theta = np.arccos(np.clip(cos_angle, -1.0, 1.0))
    return np.where(theta < np.radians(ACCEPTANCE_DEG), np.cos(1.5 * theta), 0.0)


@dataclass(frozen=True)
class NoiseLevels:
    proximity: float = 0.10  # multiplicative, uniform +-
    proximity_floor: float = 10.0  # additive, uniform 0..floor
    light: float = 0.05  # multiplicative, uniform +-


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
        rays = _name_ids(model, mujoco.mjtObj.mjOBJ_SENSOR,
                         [ray_name(prefix, s, k) for s in range(N_SENSORS)
                          for k in range(len(FAN_DEG))])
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
                    lamps: np.ndarray, gain: np.ndarray | None) -> np.ndarray:
        """(B, 8) light readings of B robots from their gathered `DataViews` rows.

        `sites` (B, n, 3) stacks `DataViews.sites`, `xmat` (B, 8, 9) `DataViews.xmat`, `lamps`
        (B, m, 3) `DataViews.lamps`; `gain` is (B, 8) from `light_noise`, or None.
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
        visible = [[not 0.0 <= ray(m, data, c, u, ARENA_GROUP, 1, body, hit) < length
                    for u, length in zip(us, lens, strict=True)]
                   for data, c, us, lens in zip(datas, centre, unit, ll, strict=True)]
        return light_readings(pos, axis, targets, np.array(visible, dtype=bool), gain)

    def ray_distances(self, data: mujoco.MjData) -> np.ndarray:
        """(8, nray) hit distances in m from the last `read_rays`; PROX_RANGE when no hit."""
        d = data.sensordata[self._ray_slice].reshape(N_SENSORS, len(FAN_DEG))
        return np.where((d < 0.0) | (d > PROX_RANGE), PROX_RANGE, d)

    def proximity(self, data: mujoco.MjData, noise: np.ndarray | None = None,
                  levels: NoiseLevels = NoiseLevels()) -> np.ndarray:
        """8 readings 0..1023; `noise` is (2, 8) uniform [-1, 1) draws, or None for none."""
        d_mm = self.ray_distances(data) * 1000.0
        clean = (np.interp(d_mm, PROX_TABLE_MM, PROX_TABLE_READING) * self._fan_weight).max(1)
        if noise is None:
            return np.rint(clean)
        noisy = clean * (1.0 + levels.proximity * noise[0]) + levels.proximity_floor * 0.5 * (
            noise[1] + 1.0)
        return np.clip(np.rint(noisy), 0.0, PROX_MAX)

    def light(self, data: mujoco.MjData, noise: np.ndarray | None = None,
              levels: NoiseLevels = NoiseLevels()) -> np.ndarray:
        """8 readings, ~500 dark .. 50 bright; `noise` is 8 uniform [-1, 1) draws or None.

        Occlusion is decided by the line of sight from the robot's centre (at sensor height)
        to the lamp: one ray per lamp, the sensors being within 27 mm of the centre.
        """
        darkening = np.zeros(N_SENSORS)
        if len(self.lamps):
            pos = data.site_xpos[self.ls_sites]
            axis = data.site_xmat[self.ls_sites][:, [0, 3, 6]]  # site x axes in world frame
            centre = data.site_xpos[self.centre]
            for lamp in self.lamps:
                target = data.xpos[lamp]
                los = target - centre
                los_len = math.sqrt(los @ los)
                hit = mujoco.mj_ray(self.model, data, centre, los / los_len, ARENA_GROUP, 1,
                                    self.body, self._hit)
                if 0.0 <= hit < los_len:
                    continue
                v = target - pos
                dist = np.sqrt((v * v).sum(axis=1))
                cos_angle = (v * axis).sum(axis=1) / dist
                darkening += angular_sensitivity(cos_angle) * light_darkening(dist)
        clean = np.maximum(LIGHT_BRIGHT, LIGHT_DARK - darkening)
        if noise is None:
            return np.rint(clean)
        return np.rint(clean * (1.0 + levels.light * noise))


@dataclass(frozen=True)
class DataViews:
    """Views into one MjData: the rangefinder distances (40,), the centre and light-sensor site
    rows of site_xpos, the light-sensor rows of site_xmat, and the lamp rows of xpos."""

    rays: np.ndarray
    sites: np.ndarray
    xmat: np.ndarray
    lamps: np.ndarray


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """Consecutive indices as a slice (a view, no copy), anything else unchanged."""
    idx = np.asarray(idx)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


_ACCEPTANCE_RAD = np.radians(ACCEPTANCE_DEG)


def _angular_sensitivity(cos_angle: np.ndarray) -> np.ndarray:
    """`angular_sensitivity` with cheaper calls, same numbers: maximum/minimum equal clip here
    (they can only differ in the sign of a zero, and arccos(-0.0) == arccos(0.0))."""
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


def proximity_readings(rays: np.ndarray, gain: np.ndarray | None = None,
                       offset: np.ndarray | None = None) -> np.ndarray:
    """(B, 8) proximity readings from raw rangefinder distances `rays` (B, 40) in m.

    Same numbers as `SensorSuite.proximity`: a distance beyond range (or -1, no hit) reads 0
    from the table either way (`left=0` for -1, the table's last value 0 beyond 120 mm), so the
    range clamp is folded into the interpolation.
    """
    lit = np.interp(rays * 1000.0, PROX_TABLE_MM, PROX_TABLE_READING, left=0.0)
    lit = lit.reshape(*rays.shape[:-1], N_SENSORS, len(FAN_DEG))
    lit *= FAN_WEIGHT
    # strongest ray: a chain of maxima is the same number as lit.max(-1) (max is exact; no
    # NaN or -0.0 arise here) and several times faster than a reduction over 5 elements
    clean = np.maximum(lit[..., 0], lit[..., 1])
    for k in range(2, len(FAN_DEG)):
        np.maximum(clean, lit[..., k], out=clean)
    if gain is None:
        return np.rint(clean, out=clean)
    clean *= gain
    clean += offset
    np.rint(clean, out=clean)
    return np.clip(clean, 0.0, PROX_MAX, out=clean)


def light_readings(pos: np.ndarray, axis: np.ndarray, lamps: np.ndarray, visible: np.ndarray,
                   gain: np.ndarray | None = None) -> np.ndarray:
    """(B, 8) light readings: sensor positions and optical axes (B, 8, 3), lamp positions
    (B, m, 3) and their visibility (B, m); the same arithmetic as `SensorSuite.light`."""
    darkening = np.zeros(pos.shape[:-1])
    for k in range(lamps.shape[1]):
        v = lamps[:, k, None, :] - pos
        dist = np.sqrt(dot3(v, v))
        cos_angle = dot3(v, axis) / dist
        term = _angular_sensitivity(cos_angle) * light_darkening(dist)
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
