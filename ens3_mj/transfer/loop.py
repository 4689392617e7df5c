"""The fixed-period controller loop shared by simulation and the real robot.

One loop for both, so what was evolved in simulation runs on the Khepera with the same sensing,
clamping and timing. Whatever happens (normal end, Ctrl-C or another termination signal, a
serial timeout, a controller bug) the loop calls ``robot.stop()`` before it returns or
re-raises; signals that arrive during the stop are held until it has gone out.
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from ens3_mj.errors import UserError
from ens3_mj.transfer.interface import Robot
from ens3_mj.transfer.protocol import MAX_SPEED, SUPPORTED_BAUDS, command_chars, link_seconds
from ens3_mj.transfer.serial_robot import clamp_speed

log = logging.getLogger(__name__)

Controller = Callable[[np.ndarray, np.ndarray], tuple[int, int]]
_NO_LIGHT = np.zeros(0, dtype=np.int64)


@dataclass
class StepRecord:
    """One control step: what was sensed and what was sent, `t` in seconds since the start."""

    step: int
    t: float
    proximity: np.ndarray
    light: np.ndarray
    left: int
    right: int
    odometry: tuple[int, int] | None = None
    busy_s: float = 0.0  # sensing + controller + sending
    overrun: bool = False  # the step (on_step included) overran its period; set after on_step


@dataclass
class LoopResult:
    """Summary of a run; `records` holds every step when keep_records is on."""

    steps: int
    elapsed_s: float
    overruns: int
    max_busy_s: float
    records: list[StepRecord] = field(default_factory=list)


def loop_commands(read_light: bool = True, read_odometry: bool = False) -> list[str]:
    """Command letters one control step sends over the serial link."""
    return ["N", *(["O"] if read_light else []), *(["H"] if read_odometry else []), "D"]


def check_link(
    period_s: float, baud: int, read_light: bool = True, read_odometry: bool = False
) -> None:
    """Refuse a control period the serial link cannot carry, before the robot moves.

    At 11 bits per character, one step's N (+ O) (+ H) + D exchange must fit in `period_s`.
    """
    if period_s <= 0:
        raise UserError(f"control period must be positive, got {period_s} s; set e.g. 0.05")
    if baud <= 0:
        raise UserError(f"baud rate must be positive, got {baud}; use one of {SUPPORTED_BAUDS}")
    cmds = loop_commands(read_light, read_odometry)
    chars = command_chars(cmds)
    need = link_seconds(baud, chars)
    if need <= period_s:
        return
    fitting = [b for b in SUPPORTED_BAUDS if link_seconds(b, chars) <= period_s]
    baud_fix = f"raise the baud rate to {fitting[0]}" if fitting else "no baud rate up to " \
        f"{SUPPORTED_BAUDS[-1]} fits"
    inputs = 16 if read_light else 8
    raise UserError(
        f"control period {period_s * 1000:.1f} ms is too short for the serial link: one step "
        f"({'+'.join(cmds)}, {inputs} inputs) moves {chars} characters = {need * 1000:.1f} ms at "
        f"{baud} baud (11 bits/char); {baud_fix} or raise the period to at least "
        f"{math.ceil(need * 1000)} ms"
    )


_DEFERRED = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                  if hasattr(signal, n))


@contextlib.contextmanager
def _signals_deferred() -> Iterator[list[int]]:
    """Hold off Ctrl-C and termination signals while the stop command is on its way."""
    caught: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    previous: dict[int, object] = {}
    try:
        for s in _DEFERRED:
            if signal.getsignal(s) is None:  # a handler from C: cannot be put back, leave it
                continue
            previous[s] = signal.signal(s, lambda signum, frame: caught.append(signum))
    except (ValueError, OSError):  # no signal support here: nothing to defer
        for s, h in previous.items():
            signal.signal(s, h)  # type: ignore[arg-type]
        yield caught
        return
    try:
        yield caught
    finally:
        for s, h in previous.items():
            signal.signal(s, h)  # type: ignore[arg-type]


def _stop_robot(robot: Robot, pending: BaseException | None) -> None:
    with _signals_deferred() as caught:
        try:
            robot.stop()
        except Exception as exc:
            if pending is None:
                raise
            log.error("robot.stop() failed after %r: %r", pending, exc)
            pending.add_note(f"robot.stop() also failed: {exc!r}; the robot may still be moving")
    if caught:
        if pending is None:
            # Deliver it now to whatever handler was in place (Ctrl-C: KeyboardInterrupt).
            signal.raise_signal(caught[0])
            return
        pending.add_note("interrupted again while stopping the robot (the stop was completed)")


@contextlib.contextmanager
def stopping(robot: Robot) -> Iterator[None]:
    """Stop `robot` if the block fails: for commands sent before `run_loop` takes over."""
    try:
        yield
    except BaseException as exc:
        _stop_robot(robot, exc)
        raise


def run_loop(
    robot: Robot,
    controller: Controller,
    period_s: float,
    duration_s: float | None = None,
    steps: int | None = None,
    read_light: bool = True,
    max_speed: int = MAX_SPEED,
    on_step: Callable[[StepRecord], None] | None = None,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
    read_odometry: bool = False,
    keep_records: bool = True,
) -> LoopResult:
    """Run `controller(proximity, light) -> (left, right)` every `period_s` on `robot`.

    Ends after `steps` steps or `duration_s` seconds (scheduled time), whichever comes first,
    or never when both are None (Ctrl-C ends it). Speeds are rounded and clamped to
    +-`max_speed`. A step that takes longer than the period is counted as an overrun and the
    schedule restarts from now (no burst of catch-up steps). Without `read_light` the
    controller gets an empty light array. ``robot.stop()`` is always called at the end; an
    exception is re-raised after it. A robot with a ``link_baud`` attribute (SerialRobot)
    is checked with `check_link` first.
    """
    if not (math.isfinite(period_s) and period_s > 0):
        raise UserError(f"control period must be a positive number of seconds, got {period_s}")
    if not 0 <= max_speed <= MAX_SPEED:
        raise UserError(f"max_speed must be in 0..{MAX_SPEED}, got {max_speed}")
    if steps is not None and steps < 0:
        raise UserError(f"steps must be >= 0, got {steps}")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s >= 0):
        raise UserError(f"duration must be a finite number >= 0 s, got {duration_s}")

    records: list[StepRecord] = []
    overruns = 0
    max_busy = 0.0
    n = 0
    t0 = clock()
    pending: BaseException | None = None
    try:
        baud = getattr(robot, "link_baud", None)
        if isinstance(baud, int):
            check_link(period_s, baud, read_light, read_odometry)
        next_t = t0
        while True:
            if steps is not None and n >= steps:
                break
            if duration_s is not None and next_t - t0 >= duration_s - 1e-9:
                break
            start = clock()
            proximity = np.asarray(robot.read_proximity())
            light = np.asarray(robot.read_light()) if read_light else _NO_LIGHT
            odometry = robot.read_odometry() if read_odometry else None
            out = controller(proximity, light)
            left, right = (clamp_speed(v, max_speed) for v in out)
            robot.set_speeds(left, right)
            end = clock()
            busy = end - start
            max_busy = max(max_busy, busy)
            next_t += period_s
            rec = StepRecord(n, start - t0, proximity, light, left, right, odometry, busy)
            if keep_records:
                records.append(rec)
            n += 1
            if on_step is not None:
                on_step(rec)
            now = clock()
            if now > next_t:
                overruns += 1
                rec.overrun = True
                next_t = now
            else:
                sleep(next_t - now)
    except BaseException as exc:
        pending = exc
        raise
    finally:
        _stop_robot(robot, pending)
    return LoopResult(n, clock() - t0, overruns, max_busy, records)
