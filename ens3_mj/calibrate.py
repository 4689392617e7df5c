"""Sensor calibration: one sensor facing a flat wall (or a lamp), noise off, as a CSV.

    python -m ens3_mj.calibrate sensor=proximity            # distance_mm,reading
    python -m ens3_mj.calibrate sensor=light plot=docs/calibration_light.png

so anyone can put the model next to the Khepera manual's tables (docs/reference/khepera.md,
section 3).
"""

from __future__ import annotations

import dataclasses
import sys

import mujoco
import numpy as np

from .cli import print_help, wants_help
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


def plot(path: str) -> None:
    """Both curves next to the manual's tables."""
    try:
        import matplotlib
    except ImportError:
        raise UserError("plot= needs matplotlib, which is not installed; install it with "
                        "pip install 'matplotlib>=3.8' (or reinstall: pip install -e .)") from None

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
    b.set(xlabel="distance to lamp (mm)", ylabel="ambient light reading",
          title="Ambient light (500 = dark)")
    b.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main(argv: list[str]) -> int:
    opts = dict(a.split("=", 1) for a in argv if "=" in a)
    if wants_help(argv):
        return print_help(__doc__, "light", prefix="robot.", heading=(
            "The sensor model takes the robot settings of task=light:"))
    unknown = [a for a in argv if "=" not in a or a.split("=", 1)[0] not in ("sensor", "plot")]
    if unknown:
        raise UserError(f"unknown argument {unknown[0]!r}; use sensor=proximity|light [plot=PNG]")
    if "plot" in opts:
        plot(opts["plot"])
        print(f"wrote {opts['plot']}", file=sys.stderr)
        if "sensor" not in opts:
            return 0
    sensor = opts.get("sensor", "proximity")
    if sensor == "proximity":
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
