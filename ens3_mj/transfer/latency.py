"""`python -m ens3_mj.transfer.latency`: how old the readings are that a controller acts on over
the serial line, measured on the virtual Khepera (the default of `robot.latency_steps`).

The controller loop of `transfer run` (N, O, then D every control period) drives the virtual
Khepera on a pseudo-terminal at the given baud rate. For every step it notes the simulation's
control step when the robot answered N (the readings) and when D arrived (the new speeds act
from the next physics step on). Their difference is the latency in control periods: 0 means
the speeds act on readings as fresh as in the simulation with `latency_steps=0`, 1 one period
older. It depends on the phase between the two clocks, so each trial starts at a random phase:

    python -m ens3_mj.transfer.latency baud=38400 trials=16 steps=25
"""

from __future__ import annotations

import collections
import random
import sys
import time

import numpy as np

from ..cli import Key, emit, key_table, parse_keys, wants_help
from ..errors import run_cli
from .loop import run_loop
from .protocol import KheperaClient
from .serial_robot import SerialRobot
from .virtual import virtual_khepera

KEYS = (
    Key("task", default="light", help="task whose virtual Khepera answers"),
    Key("baud", int, 38400, "baud rate of the serial line", lo=1, hi=10**7),
    Key("trials", int, 16, "trials, each at a random phase against the robot's clock", lo=1),
    Key("steps", int, 25, "control steps per trial (the first and last are left out)", lo=3),
    Key("seed", int, 0, "seed of the virtual Khepera and of the phases", lo=0, hi=2**31 - 1),
)


def reading_age(task: str = "light", baud: int = 38400, trials: int = 16, steps: int = 25,
                seed: int = 0) -> dict[int, int]:
    """Count of control steps by the age (control periods) of the proximity readings the
    controller's speeds act on; the first and last step of each trial are left out."""
    ages: collections.Counter[int] = collections.Counter()
    rng = random.Random(seed)
    with virtual_khepera(task, seed=seed, baud=baud) as (path, sim, _):
        events: list[tuple[str, int]] = []
        read, setter = sim.read_proximity, sim.set_speeds

        def read_proximity() -> np.ndarray:
            events.append(("N", sim.episode.t))
            return read()

        def set_speeds(left: int, right: int) -> None:
            events.append(("D", sim.episode.t))
            setter(left, right)

        sim.read_proximity, sim.set_speeds = read_proximity, set_speeds  # type: ignore
        period = sim.spec.robot.control_period
        with KheperaClient(path, baud=baud, timeout=0.3) as client:
            robot = SerialRobot(client)
            for _ in range(trials):
                time.sleep(rng.uniform(0.0, period))  # a random phase against the robot's clock
                events.clear()
                run_loop(robot, lambda p, light: (3, 3), period, steps=steps)
                pairs, t_read = [], None
                for kind, t in events:
                    if kind == "N":
                        t_read = t
                    elif t_read is not None:
                        pairs.append(t - t_read)
                        t_read = None
                ages.update(pairs[1:-1])
    return dict(sorted(ages.items()))


def main(argv: list[str]) -> int:
    if wants_help(argv):
        emit(__doc__.rstrip() + "\n\n" + key_table(KEYS))
        return 0
    a = parse_keys(argv, KEYS, hint="e.g. baud=38400 trials=16")
    ages = reading_age(a.task, a.baud, a.trials, a.steps, a.seed)
    n = sum(ages.values())
    print("age_control_periods,steps")
    for age, count in ages.items():
        print(f"{age},{count}")
    mean = sum(a * c for a, c in ages.items()) / max(n, 1)
    print(f"mean age {mean:.2f} control periods over {n} steps", file=sys.stderr)
    return 0


if __name__ == "__main__":
    run_cli(main)
