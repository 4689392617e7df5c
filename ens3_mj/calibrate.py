"""Sensor calibration: one sensor facing a flat wall (or a lamp), noise off, as a CSV.

    python -m ens3_mj.calibrate sensor=proximity            # distance_mm,reading
    python -m ens3_mj.calibrate sensor=light plot=docs/calibration_light.png
    python -m ens3_mj.calibrate sensor=light geometry=overhead   # lamp straight above the robot

so anyone can put the model next to the Khepera manual's tables (reference khepera.md 3).
"""

from __future__ import annotations

import dataclasses
import sys

import mujoco
import numpy as np

from .config import load_spec
from .episode import Episode
from .errors import UserError, run_cli
from .evaluator import compile_model
from .sensors import (
    LIGHT_TABLE_MM,
    LIGHT_TABLE_READING,
    PROX_TABLE_MM,
    PROX_TABLE_READING,
)

SENSOR = 2  # front sensor, left of centre: heading 0, 27 mm ahead of the robot's centre
SENSOR_X = 0.027
WALL_X = 0.5  # m: face of the calibration wall
PROX_MM = [5, 8, 10, 15, 20, 25, 30, 35, 40, 50, 60, 70, 80, 90, 100, 110, 120, 130]
LIGHT_MM = [50, 75, 100, 150, 200, 300, 400, 550, 750, 900, 1000, 1200]


def _episode(arena: dict) -> tuple[Episode, mujoco.MjData]:
    spec = dataclasses.replace(load_spec("light"), arena=arena)
    model = compile_model(spec)
    return Episode(spec, model, noise=False, light=True), mujoco.MjData(model)


def proximity_curve(distances_mm: list[float]) -> np.ndarray:
    """Reading of sensor 2 facing a flat wall at each distance (mm from the sensor)."""
    arena = {"size": 3.0, "obstacles": [{"shape": "box", "pos": [WALL_X + 0.05, 0.0],
                                         "size": [0.05, 0.5], "yaw": 0}], "lamps": []}
    ep, data = _episode(arena)
    out = []
    for d in distances_mm:
        ep.place(data, WALL_X - d / 1000.0 - SENSOR_X, 0.0075, 0.0)
        out.append(ep.proximity[SENSOR])
    return np.array(out)


def light_curve(distances_mm: list[float]) -> np.ndarray:
    """Reading of light sensor 2 facing a lamp at each distance (mm), at the lamp's height."""
    z = 0.0144
    arena = {"size": 3.0, "obstacles": [], "lamps": [{"pos": [1.0, 0.0075], "height": z}]}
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


def plot(path: str) -> None:
    """Both curves next to the manual's tables."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    mm = np.arange(4, 131, 1.0)
    a.plot(mm, proximity_curve(list(mm)), label="ens3-mj (sensor 2, flat wall)")
    a.plot(PROX_TABLE_MM[1:-1], PROX_TABLE_READING[1:-1], "o", label="Khepera manual (white paper)")
    a.fill_between(mm, 0.85 * np.interp(mm, PROX_TABLE_MM, PROX_TABLE_READING),
                   1.15 * np.interp(mm, PROX_TABLE_MM, PROX_TABLE_READING), alpha=0.15,
                   label="+-15 %")
    a.set(xlabel="distance to wall (mm)", ylabel="proximity reading", title="IR proximity")
    a.legend()
    lm = np.arange(50, 1201, 10.0)
    b.plot(lm, light_curve(list(lm)), label="ens3-mj (sensor 2, facing lamp)")
    b.plot(LIGHT_TABLE_MM[1:], LIGHT_TABLE_READING[1:], "o", label="Khepera manual (50 W lamp)")
    plot_light_overhead(b)
    b.set(xlabel="distance to lamp (mm)", ylabel="ambient light reading",
          title="Ambient light (500 = dark)")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str]) -> int:
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    unknown = [a for a in argv
               if "=" not in a or a.split("=", 1)[0] not in ("sensor", "plot", "geometry")]
    if unknown or "--help" in argv:
        if "--help" in argv:
            print(__doc__)
            return 0
        raise UserError(f"unknown argument {unknown[0]!r}; use sensor=proximity|light [plot=PNG]")
    if "plot" in opts:
        plot(opts["plot"])
        print(f"wrote {opts['plot']}", file=sys.stderr)
        if "sensor" not in opts:
            return 0
    sensor = opts.get("sensor", "proximity")
    geometry = opts.get("geometry", "plane")
    if geometry not in ("plane", "overhead") or (geometry == "overhead" and sensor != "light"):
        raise UserError(f"geometry={geometry!r} invalid; use geometry=overhead with sensor=light "
                        "(lamp above the robot) or leave it out (in the plane)")
    if geometry == "overhead":
        dist, reading = LIGHT_OVERHEAD_MM, light_overhead_curve(LIGHT_OVERHEAD_MM)
    elif sensor == "proximity":
        dist, reading = PROX_MM, proximity_curve(PROX_MM)
    elif sensor == "light":
        dist, reading = LIGHT_MM, light_curve(LIGHT_MM)
    else:
        raise UserError(f"sensor={sensor!r} unknown; use sensor=proximity or sensor=light")
    print("distance_mm,reading")
    for d, r in zip(dist, reading, strict=True):
        print(f"{d},{int(r)}")
    return 0


if __name__ == "__main__":
    run_cli(main)
