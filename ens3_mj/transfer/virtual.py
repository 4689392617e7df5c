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

from ..cli import Key, help_table, parse_keys
from ..config import TaskSpec, load_spec
from ..errors import UserError, run_cli
from .emulator import Faults, KheperaEmulator
from .sim_robot import SimRobot

DEFAULT_TWIN_DAY = 3
# every key, declared once: parsing, the one-line errors and --help
KEY_LIST: tuple[Key, ...] = (
    Key("task", default="light", help="task whose arena, sensors and noise are simulated "
        "(tasks/NAME.yaml)"),
    Key("seed", int, 0, "start pose and noise draws, as in `transfer check seed=` "
        "(0..2**31-1)", lo=0, hi=2**31 - 1),
    Key("baud", int, 38400, "baud rate whose wire time each reply is delayed by", lo=1,
        hi=10**7),
    Key("time_scale", float, 1.0, "simulated seconds per real second (0 < s <= 10)", lo=0.0,
        hi=10.0, lo_open=True),
    Key("drop", float, 0.0, "probability that a reply is lost (0..1)", lo=0.0, hi=1.0),
    Key("garble", float, 0.0, "probability that a reply is corrupted detectably (0..1)",
        lo=0.0, hi=1.0),
    Key("stall_after", int, None, "go silent after this many command lines (once)", lo=0,
        hi=2**31 - 1, shown="never", example="100"),
    Key("stall_seconds", float, 1.0, "how long the stall lasts, seconds (0..3600)", lo=0.0,
        hi=3600.0),
    Key("noise", default="true", help="sensor noise as in evolution: true or false",
        choices=("true", "false")),
    Key("duration", float, 0.0, "seconds to serve, then exit; 0 = until Ctrl-C or SIGTERM "
        "(0..3600)", lo=0.0, hi=3600.0),
    Key("robot", default="model", help="model (IR sensors of the task's robot.ir_model) or "
        "measured (a twin of the measured Khepera II: its own per-sensor curves)",
        choices=("model", "measured")),
    Key("day", int, DEFAULT_TWIN_DAY, "robot=measured only: the calibration day the twin "
        "reads (3, 30, 31)"),
)
# key -> (default, one line) for --help; a test checks that every key has one
HELP: dict[str, tuple[str, str]] = help_table(KEY_LIST)
KEYS = set(HELP)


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
def virtual_khepera(task: str | TaskSpec, seed: int = 0, baud: int = 38400, time_scale: float = 1.0,
                    faults: Faults | None = None, noise: bool = True,
                    twin_day: int | None = None) -> Iterator[
                        tuple[str, SimRobot, KheperaEmulator]]:
    """A running virtual Khepera: (pty path, the simulated robot, the protocol emulator);
    `task` is a task name or its TaskSpec; `twin_day` makes it the twin of the measured robot
    on that day."""
    spec = task if isinstance(task, TaskSpec) else load_spec(task)
    robot = SimRobot(spec, seed=seed, noise=noise, twin_day=twin_day)
    emulator = KheperaEmulator(robot, baud=baud, faults=faults, seed=seed)
    path = emulator.start()
    robot.start(time_scale=time_scale)
    try:
        yield path, robot, emulator
    finally:
        robot.stop_simulation()
        emulator.stop()


def main(argv: list[str]) -> int:
    from ..cli import wants_help
    from .cli import render_help, say

    if wants_help(argv):
        say(render_help("python -m ens3_mj.transfer.virtual [key=value ...]",
                        __doc__, KEY_LIST, exit_codes=False))
        return 0
    a = parse_keys(argv, KEY_LIST, hint="e.g. task=light baud=38400")
    faults = Faults(drop_prob=a.drop, garble_prob=a.garble, stall_after=a.stall_after,
                    stall_seconds=a.stall_seconds)
    twin = twin_day({k: a[k] for k in ("robot", "day") if k in a.given})
    with virtual_khepera(a.task, a.seed, a.baud, a.time_scale, faults, a.noise == "true",
                         twin) as (path, _, _):
        say(path)
        print(f"virtual Khepera ({a.task}) on {path}; Ctrl-C to stop",
              file=sys.stderr, flush=True)
        done = threading.Event()
        signal.signal(signal.SIGTERM, lambda *_: done.set())
        try:
            done.wait(a.duration if a.duration > 0 else None)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    run_cli(main)
