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
`--help` lists every key with its default.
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
# key -> (default, one line) for --help; a test checks that every key has one
HELP: dict[str, tuple[str, str]] = {
    "task": ("light", "task whose arena, sensors and noise are simulated (tasks/NAME.yaml)"),
    "seed": ("0", "start pose and noise draws, as in `transfer check seed=` (0..2**31-1)"),
    "baud": ("38400", "baud rate whose wire time each reply is delayed by"),
    "time_scale": ("1", "simulated seconds per real second (0 < s <= 10)"),
    "drop": ("0", "probability that a reply is lost (0..1)"),
    "garble": ("0", "probability that a reply is corrupted detectably (0..1)"),
    "stall_after": ("never", "go silent after this many command lines (once)"),
    "stall_seconds": ("1", "how long the stall lasts, seconds (0..3600)"),
    "noise": ("true", "sensor noise as in evolution: true or false"),
    "duration": ("0", "seconds to serve, then exit; 0 = until Ctrl-C or SIGTERM (0..3600)"),
    "robot": ("model", "model (IR sensors of the task's robot.ir_model) or measured (a twin of the "
                       "measured Khepera II: its own per-sensor curves)"),
    "day": ("3", "robot=measured only: the calibration day the twin reads (3, 30, 31)"),
}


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
    from .cli import choice, finite, integer, render_help, say, wants_help

    if wants_help(argv):
        say(render_help("python -m ens3_mj.transfer.virtual [key=value ...]",
                        __doc__, HELP, exit_codes=False))
        return 0
    opts = parse_kv(argv, KEYS, "e.g. task=light baud=38400")
    faults = Faults(drop_prob=finite(opts, "drop", 0.0, 0.0, 1.0),
                    garble_prob=finite(opts, "garble", 0.0, 0.0, 1.0),
                    stall_after=integer(opts, "stall_after", 0, 0, 2**31 - 1)
                    if "stall_after" in opts else None,
                    stall_seconds=finite(opts, "stall_seconds", 1.0, 0.0, 3600.0))
    duration = finite(opts, "duration", 0.0, 0.0, 3600.0)
    noise = choice(opts, "noise", "true", ("true", "false")) == "true"
    with virtual_khepera(opts.get("task", "light"), integer(opts, "seed", 0, 0, 2**31 - 1),
                         integer(opts, "baud", 38400, 1, 10**7),
                         finite(opts, "time_scale", 1.0, 0.0, 10.0, lo_open=True), faults,
                         noise, twin_day(opts)) as (path, _, _):
        say(path)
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
