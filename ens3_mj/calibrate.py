"""Sensor calibration: one sensor facing a flat wall (or a lamp), noise off, as a CSV.

    python -m ens3_mj.calibrate sensor=proximity            # distance_mm,reading (nominal)
    python -m ens3_mj.calibrate sensor=proximity robots=200 # distance_mm,p05,p50,p95
    python -m ens3_mj.calibrate sensor=proximity ir_model=ksim
    python -m ens3_mj.calibrate sensor=light plot=docs/calibration_light.png
    python -m ens3_mj.calibrate sensor=light geometry=overhead   # lamp straight above the robot

so anyone can put the model next to the measured curves (data/khepera2_ir_measured.json)
and the Khepera manual's tables (docs/reference/khepera.md, section 3). `robots=N` draws N
robots (episode seeds 0..N-1, per-sensor gains and floors of robot.ir_model) and reads each of
their 8 sensors facing a flat wall along its own axis at 0..90 mm, noise on; the CSV gives the
5th, 50th and 95th percentile over the N x 8 readings at each distance.
"""

from __future__ import annotations

import dataclasses
import math
import sys

import mujoco
import numpy as np

from . import progress
from .cli import Key, key_table, parse_keys, print_help, wants_help
from .config import load_spec
from .episode import Episode
from .errors import UserError, run_cli
from .evaluation import compile_model
from .robot import dimensions
from .sensors import LIGHT_TABLE_MM, LIGHT_TABLE_READING

SENSOR = 2  # front sensor, left of centre: heading 0, 27 mm ahead of the robot's centre
SENSOR_X, SENSOR_Y, _ = dimensions().sites[f"ir{SENSOR}"]  # m, in the robot frame
LS_Z = dimensions().sites[f"ls{SENSOR}"][2]  # m: height of the light sensor
WALL_X = 0.5  # m: face of the calibration wall
BAND_MM = list(range(0, 91, 10))
PROX_MM = [5, 8, 10, 15, 20, 25, 30, 35, 40, 50, 60, 70, 80, 90, 100, 110, 120, 130]
LIGHT_MM = [50, 75, 100, 150, 200, 300, 400, 550, 750, 900, 1000, 1200]


def _episode(arena: dict) -> tuple[Episode, mujoco.MjData]:
    spec = dataclasses.replace(load_spec("light"), arena=arena)
    model = compile_model(spec)
    return Episode(spec, model, noise=False, light=True), mujoco.MjData(model)


WALL_ARENA = {"size": 3.0, "obstacles": [{"shape": "box", "pos": [WALL_X + 0.05, 0.0],
                                           "size": [0.05, 0.5], "yaw": 0}], "lamps": []}


def _wall_episode(ir_model: str | None, noise: bool, steps: int = 1
                  ) -> tuple[Episode, mujoco.MjData]:
    """An episode in front of the calibration wall with robot.ir_model = `ir_model`."""
    overrides = [f"robot.ir_model={ir_model}"] if ir_model else []
    spec = dataclasses.replace(load_spec("obstacle", overrides), arena=WALL_ARENA, steps=steps)
    model = compile_model(spec)
    return Episode(spec, model, noise=noise, light=False), mujoco.MjData(model)


def _facing_poses(ep: Episode, data: mujoco.MjData, distances_mm: list[float]
                  ) -> list[list[tuple[float, float, float]]]:
    """Per sensor, the robot poses that put that sensor `d` mm from the wall, facing it."""
    poses = []
    sites = ep.sensors.ls_sites  # same x, y and heading as the IR sites (models/khepera.xml)
    for s in range(8):
        ep.place(data, 0.0, 0.0, 0.0)
        heading = math.atan2(data.site_xmat[sites[s]][3], data.site_xmat[sites[s]][0])
        ep.place(data, 0.0, 0.0, -heading)
        px, py = data.site_xpos[sites[s]][:2]
        poses.append([(WALL_X - d / 1000.0 - px, -py, -heading) for d in distances_mm])
    return poses


def proximity_band(robots: int, distances_mm: list[float] | None = None,
                   ir_model: str | None = None) -> np.ndarray:
    """(len(distances), 3): 5th/50th/95th percentile over `robots` drawn robots x 8 sensors of
    the reading of a sensor facing a flat wall along its axis, noise on."""
    mm = BAND_MM if distances_mm is None else list(distances_mm)
    ep, data = _wall_episode(ir_model, noise=True, steps=8 * len(mm))
    ep.reset(data, 0)
    poses = _facing_poses(ep, data, mm)
    out = np.zeros((robots, 8, len(mm)))
    for k in progress.track(range(robots), "simulated robots", "robots"):
        mujoco.mj_resetData(ep.model, data)
        ep.reset(data, k)
        for s in range(8):
            for j, pose in enumerate(poses[s]):
                ep.t = s * len(mm) + j  # a fresh per-reading noise draw for every reading
                ep.place(data, *pose)
                out[k, s, j] = ep.proximity[s]
    return np.percentile(out.reshape(-1, len(mm)), [5, 50, 95], axis=0).T


def proximity_curve(distances_mm: list[float], ir_model: str | None = None) -> np.ndarray:
    """Reading of sensor 2 facing a flat wall at each distance (mm from the sensor), noise off
    (the nominal sensor of robot.ir_model: the default model unless `ir_model` is given)."""
    ep, data = _wall_episode(ir_model, noise=False)
    out = []
    for d in distances_mm:
        ep.place(data, WALL_X - d / 1000.0 - SENSOR_X, SENSOR_Y, 0.0)
        out.append(ep.proximity[SENSOR])
    return np.array(out)


def light_curve(distances_mm: list[float]) -> np.ndarray:
    """Reading of light sensor 2 facing a lamp at each distance (mm), at the lamp's height."""
    z = LS_Z
    arena = {"size": 3.0, "obstacles": [], "lamps": [{"pos": [1.0, SENSOR_Y], "height": z}]}
    ep, data = _episode(arena)
    out = []
    for d in distances_mm:
        ep.place(data, 1.0 - d / 1000.0 - SENSOR_X, 0.0, 0.0)
        out.append(ep.light[SENSOR])
    return np.array(out)


LIGHT_OVERHEAD_MM = [75, 100, 150, 200, 300, 400, 550, 750, 900]


def light_overhead_curve(distances_mm: list[float], sensor: int = SENSOR) -> np.ndarray:
    """Reading of light sensor `sensor` with the lamp straight above the robot's centre, each
    distance (mm) above the sensors' plane: the geometry the manual's 50 W table was taken in.
    `sensor=None` gives all 8 readings per distance."""
    arena = {"size": 3.0, "obstacles": [], "lamps": [{"pos": [0.0, 0.0], "height": 0.5}]}
    ep, data = _episode(arena)
    lamp = int(ep.sensors.lamps[0])
    z_sensors = float(ep.model.site_pos[ep.sensors.ls_sites[0]][2]) + ep.rest_z
    out = []
    for d in distances_mm:
        ep.model.body_pos[lamp] = (0.0, 0.0, z_sensors + d / 1000.0)
        ep.place(data, 0.0, 0.0, 0.0)
        out.append(ep.light.copy() if sensor is None else ep.light[sensor])
    return np.array(out)


def plot_light_overhead(ax) -> None:
    """The overhead curve (the table's own geometry) on the light panel `ax`."""
    mm = np.arange(75, 1001, 25.0)
    ax.plot(mm, light_overhead_curve(list(mm)), "--", label="ens3-mj (lamp straight above)")


def proximity_panel(ax, robots: int = 200) -> None:
    """The default model's band over `robots` drawn robots (p05..p95, p50) next to the 24
    measured curves, with the nominal roadnarrows and ksim curves for comparison."""
    from .irdata import DISTANCES_MM, measured_curves

    for k, curves in enumerate(measured_curves().values()):
        for s, c in enumerate(curves):
            ax.plot(DISTANCES_MM, c, color="0.6", lw=0.8, alpha=0.8,
                    label="real Khepera II, 8 sensors x 3 days" if k == s == 0 else None)
    mm = np.arange(0.0, 91.0, 2.0)
    band = proximity_band(robots, list(mm))
    ax.fill_between(mm, band[:, 0], band[:, 2], color="C0", alpha=0.25,
                    label=f"ir_model=measured, p05..p95 ({robots} robots x 8 sensors)")
    ax.plot(mm, band[:, 1], color="C0", lw=2, label="ir_model=measured, p50")
    fine = np.arange(0.0, 121.0, 1.0)
    ax.plot(fine, proximity_curve(list(fine), "roadnarrows"), "C1--", lw=1.2,
            label="ir_model=roadnarrows (earlier default)")
    ax.plot(fine, proximity_curve(list(fine), "ksim"), "C3:", lw=1.5,
            label="ir_model=ksim (paper's simulator)")
    ax.set(xlabel="sensor to flat wall (mm)", ylabel="proximity reading", xlim=(0, 120),
           ylim=(0, 1050), title="IR proximity, each sensor facing a wall")
    ax.legend(fontsize=7)


def plot(path: str, robots: int = 200) -> None:
    """Both sensors next to their data (proximity: `proximity_panel`)."""
    try:
        import matplotlib
    except ImportError:
        raise UserError("plot= needs matplotlib, which is not installed; install it with "
                        "pip install 'matplotlib>=3.8' (or reinstall: pip install -e .)") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.5))
    proximity_panel(a, robots)
    lm = np.arange(50, 1201, 10.0)
    b.plot(lm, light_curve(list(lm)), label="ens3-mj (sensor 2, facing lamp)")
    b.plot(LIGHT_TABLE_MM[1:], LIGHT_TABLE_READING[1:], "o", label="Khepera manual (50 W lamp)")
    plot_light_overhead(b)
    b.set(xlabel="distance to lamp (mm)", ylabel="ambient light reading",
          title="Ambient light (500 = dark)")
    b.legend()
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=100)
    except OSError as exc:
        raise UserError(f"plot={path}: cannot write it ({exc.strerror or exc}); give a path in "
                        "an existing, writable folder") from None


def _ir_models() -> tuple[str, ...]:
    from .sensors import IR_MODELS

    return IR_MODELS


KEYS = (
    Key("sensor", str, "proximity", "the sensor to calibrate", choices=("proximity", "light")),
    Key("plot", str, None, "also write the curves with the measured ones as a PNG"),
    Key("geometry", str, "plane", "overhead (sensor=light only): the lamp straight above the "
        "robot; plane: in the plane", choices=("plane", "overhead")),
    Key("robots", int, 0, "draw N robots and print the 5/50/95 % band (0 = the nominal curve)",
        lo=0),
    Key("ir_model", str, None, "the IR model (default: the task's robot.ir_model)",
        choices=_ir_models, shown="the task's"),
)


def print_band(robots: int, ir_model: str | None = None) -> None:
    """The CSV distance_mm,p05,p50,p95 of `proximity_band` at 0..90 mm."""
    band = proximity_band(robots, BAND_MM, ir_model)
    print("distance_mm,p05,p50,p95")
    for d, (p05, p50, p95) in zip(BAND_MM, band, strict=True):
        print(f"{d},{p05:g},{p50:g},{p95:g}")


def main(argv: list[str]) -> int:
    if wants_help(argv):
        return print_help(__doc__.rstrip() + "\n\n" + key_table(KEYS), "light", prefix="robot.",
                          heading="The sensor model takes the robot settings of task=light:")
    args = parse_keys(argv, KEYS)
    robots, ir_model = args.robots, args.ir_model
    if "plot" in args.given:
        plot(args.plot, robots or 200)
        print(f"wrote {args.plot}", file=sys.stderr)
        if "sensor" not in args.given:
            return 0
    sensor, geometry = args.sensor, args.geometry
    if geometry == "overhead" and sensor != "light":
        raise UserError(f"geometry={geometry!r} invalid; use geometry=overhead with sensor=light "
                        "(lamp above the robot) or leave it out (in the plane)")
    if geometry == "overhead":
        dist, reading = LIGHT_OVERHEAD_MM, light_overhead_curve(LIGHT_OVERHEAD_MM)
    elif sensor == "proximity" and robots:
        print_band(robots, ir_model)
        return 0
    elif sensor == "proximity":
        dist, reading = PROX_MM, proximity_curve(PROX_MM, ir_model)
    else:
        dist, reading = LIGHT_MM, light_curve(LIGHT_MM)
    print("distance_mm,reading")
    for d, r in zip(dist, reading, strict=True):
        print(f"{d},{int(r)}")
    return 0


if __name__ == "__main__":
    run_cli(main)
