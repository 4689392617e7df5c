"""`python -m ens3_mj.transfer.virtual task=light`: a virtual Khepera on a pseudo-terminal.

It prints the device path (e.g. /dev/pts/7) and answers the Khepera I/II serial protocol from
a MuJoCo simulation of the task's arena running in real time, with the simulation's sensor
noise and the serial latency of the baud rate. Point any Khepera client at the printed path:

    python -m ens3_mj.transfer.virtual task=light seed=3 baud=38400 [drop=0.01 garble=0.01]
    python -m ens3_mj.transfer run genome=runs/light-seed0/best.json task=light port=/dev/pts/7

Faults: drop=P (replies lost), garble=P (replies corrupted), stall_after=N stall_seconds=S.

`robot=measured [day=3]` answers as a virtual twin of the measured Khepera II: its IR
sensors follow that calibration day's own per-sensor curves (a lookup interpolated in the
ray distance, docs/transfer.md), not the statistical model evolution drew robots from.
`robot=model` (the default) uses the task's robot.ir_model.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

from ..config import load_spec
from ..errors import UserError, run_cli
from .emulator import Faults, KheperaEmulator
from .sim_robot import SimRobot

KEYS = {"task", "seed", "baud", "time_scale", "drop", "garble", "stall_after", "stall_seconds",
        "noise", "duration", "robot", "day"}
DEFAULT_TWIN_DAY = 3


def parse_kv(argv: list[str], keys: set[str], usage: str) -> dict[str, str]:
    """key=value arguments; an unknown key or a bare word is a one-line error."""
    out: dict[str, str] = {}
    for a in argv:
        if "=" not in a:
            raise UserError(f"argument {a!r} is not key=value; {usage}")
        k, v = a.split("=", 1)
        if k not in keys:
            raise UserError(f"unknown key {k!r}; known keys: {', '.join(sorted(keys))}")
        out[k] = v
    return out


def number(opts: dict[str, str], key: str, default: float, kind=float) -> float:
    try:
        return kind(opts.get(key, default))
    except ValueError:
        raise UserError(f"{key}={opts[key]!r} is not a {kind.__name__}") from None


def twin_day(opts: dict[str, str]) -> int | None:
    """The measured day of `robot=measured [day=N]`, or None for `robot=model` (default)."""
    from ..irdata import measured_curves

    robot = opts.get("robot", "model")
    if robot not in ("model", "measured"):
        raise UserError(f"robot={robot!r} unknown; use robot=model or robot=measured [day=N]")
    if robot == "model":
        if "day" in opts:
            raise UserError("day=N needs robot=measured")
        return None
    days = sorted(measured_curves())
    day = int(number(opts, "day", DEFAULT_TWIN_DAY, int))
    if day not in days:
        raise UserError(f"day={day} was not measured; measured days: "
                        f"{', '.join(map(str, days))}")
    return day


@contextlib.contextmanager
def virtual_khepera(task: str, seed: int = 0, baud: int = 38400, time_scale: float = 1.0,
                    faults: Faults | None = None, noise: bool = True,
                    twin_day: int | None = None) -> Iterator[
                        tuple[str, SimRobot, KheperaEmulator]]:
    """A running virtual Khepera: (pty path, the simulated robot, the protocol emulator);
    `twin_day` makes it the twin of the measured robot on that day."""
    robot = SimRobot(load_spec(task), seed=seed, noise=noise, twin_day=twin_day)
    emulator = KheperaEmulator(robot, baud=baud, faults=faults, seed=seed)
    path = emulator.start()
    robot.start(time_scale=time_scale)
    try:
        yield path, robot, emulator
    finally:
        robot.stop_simulation()
        emulator.stop()


def main(argv: list[str]) -> int:
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__)
        return 0
    opts = parse_kv(argv, KEYS, "e.g. task=light baud=38400")
    faults = Faults(drop_prob=number(opts, "drop", 0.0), garble_prob=number(opts, "garble", 0.0),
                    stall_after=int(opts["stall_after"]) if "stall_after" in opts else None,
                    stall_seconds=number(opts, "stall_seconds", 1.0))
    duration = number(opts, "duration", 0.0)
    with virtual_khepera(opts.get("task", "light"), int(number(opts, "seed", 0, int)),
                         int(number(opts, "baud", 38400, int)),
                         number(opts, "time_scale", 1.0), faults,
                         opts.get("noise", "true").lower() != "false",
                         twin_day(opts)) as (path, _, _):
        print(path, flush=True)
        print(f"virtual Khepera ({opts.get('task', 'light')}) on {path}; Ctrl-C to stop",
              file=sys.stderr, flush=True)
        done = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: done.set())
        try:
            done.wait(duration if duration > 0 else None)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    run_cli(main)
