"""How the transfer commands end: exit codes, one stderr line per failure, signals, --help.

A robot on a serial line must never be left moving because the program died in a way nobody
planned for, and the person at the robot needs one line saying what happened and what to check,
not a traceback. Everything here serves that: termination signals become an exception the
control loop handles like Ctrl-C (so its ``finally`` sends D,0,0), every way out is mapped to
one documented exit code, and help and results survive a closed pipe.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from ..cli import Key, key_table
from ..errors import UserError, run_guarded
from .protocol import (
    KheperaCommandError,
    KheperaLinkError,
    KheperaReplyError,
    KheperaTimeout,
)
from .serial_robot import NonFiniteOutput

EXIT_OK = 0
EXIT_NO_TRANSFER = 1  # `check` finished and the verdict is "does not transfer"
EXIT_USAGE = 2  # bad input: nothing was sent to the robot
EXIT_LINK = 3  # the serial port failed under us (unplugged adapter, closed pty)
EXIT_TIMEOUT = 4  # the robot stopped answering (stall longer than the timeout x attempts)
EXIT_REPLY = 5  # replies kept coming back garbled, or the robot rejected a command (z,...)
EXIT_OUTPUT = 6  # the genome's network produced NaN/inf while driving
EXIT_INTERNAL = 70  # a bug in ens3-mj (EX_SOFTWARE); the robot was still stopped

SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                if hasattr(signal, n))

EXIT_CODES = (
    (EXIT_OK, "done (check: the genome transfers)"),
    (EXIT_NO_TRANSFER, "check only: finished, verdict 'does not transfer'"),
    (EXIT_USAGE, "bad input (key, value, genome, port path): nothing was sent to the robot"),
    (EXIT_LINK, "serial link lost (port failed: unplugged adapter, closed pty)"),
    (EXIT_TIMEOUT, "robot timeout (no reply within timeout x 4 attempts: stall, power, baud)"),
    (EXIT_REPLY, "robot reply error (persistently garbled replies, or a z,... rejection)"),
    (EXIT_OUTPUT, "the genome's network output NaN/inf while driving"),
    (EXIT_INTERNAL, "internal error (a bug; set ENS3_MJ_DEBUG=1 for the traceback)"),
    (128 + 1, "SIGHUP"), (128 + 2, "SIGINT (Ctrl-C)"), (128 + 3, "SIGQUIT"),
    (128 + 15, "SIGTERM"),
)


class Signalled(KeyboardInterrupt):
    """A termination signal (SIGINT, SIGTERM, SIGHUP, SIGQUIT) raised in the main thread, so
    the control loop stops the robot exactly as it does for Ctrl-C."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@dataclass
class Session:
    """What the command was doing, for the one line that says how it ended."""

    phase: str = "starting"  # starting, simulating, driving, finishing
    step: int = 0
    steps: int = 0
    elapsed_s: float = 0.0
    duration_s: float = 0.0
    robot: Any = None  # the SerialRobot once the port is open
    port: str = ""


@contextlib.contextmanager
def termination_signals(then_ignore: bool = False) -> Iterator[None]:
    """Turn the first termination signal into `Signalled`; later ones are ignored (the stop
    is already on its way). Only in the main thread; previous handlers come back on exit, or
    with `then_ignore` (a process about to exit) the signals stay ignored, so a late one
    cannot replace the exit code already decided."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    seen: list[int] = []

    def handler(signum: int, frame: object) -> None:
        if seen:
            return
        seen.append(signum)
        raise Signalled(signum)

    previous = {s: signal.signal(s, handler) for s in SIGNALS if signal.getsignal(s) is not None}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, signal.SIG_IGN if then_ignore else h)


def _stop_status(session: Session) -> str:
    robot = session.robot
    state = getattr(robot, "stop_acknowledged", None)
    if state is True:
        return "the robot was stopped (D,0,0 acknowledged)"
    if state is False and not getattr(robot, "driven", True):
        return "the robot never acknowledged a command and was not driven"
    if state is False:
        return ("the stop D,0,0 was sent but never acknowledged: the robot may still be moving, "
                "switch it off")
    return "the robot was not driven"


def _where(session: Session) -> str:
    if session.phase == "driving":
        return (f" at step {session.step} ({session.elapsed_s:.1f} of {session.duration_s:g} s"
                " on the robot)")
    if session.phase == "simulating":
        return " while simulating (before the robot moved)"
    if session.phase == "finishing":
        return " after the robot run"
    return " before the robot moved"


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def describe(exc: BaseException, session: Session) -> tuple[int, str]:
    """The exit code and the one stderr line for an exception that ended a command."""
    where, stop = _where(session), _stop_status(session)
    msg = _one_line(exc)
    if isinstance(exc, UserError):
        return EXIT_USAGE, f"error: {msg}"
    if isinstance(exc, Signalled | KeyboardInterrupt):
        signum = exc.signum if isinstance(exc, Signalled) else signal.SIGINT
        name = signal.Signals(signum).name
        return 128 + signum, f"interrupted by {name}{where}; {stop}"
    if isinstance(exc, KheperaLinkError):
        return EXIT_LINK, (f"error: serial link lost{where}: {msg}; {stop}; check the cable or "
                           "USB adapter and the robot's power, then run again")
    if isinstance(exc, KheperaTimeout):
        return EXIT_TIMEOUT, f"error: robot timeout{where}: {msg}; {stop}"
    if isinstance(exc, KheperaCommandError):
        return EXIT_REPLY, (f"error: robot rejected a command{where}: {msg}; {stop}; check that "
                            "the robot runs the Khepera BIOS protocol")
    if isinstance(exc, KheperaReplyError):
        return EXIT_REPLY, f"error: robot reply error{where}: {msg}; {stop}"
    if isinstance(exc, NonFiniteOutput):
        return EXIT_OUTPUT, (f"error: {msg}{where}; {stop}; this genome cannot drive a robot, "
                             "pick another one (replay it in simulation to see why)")
    if isinstance(exc, OSError) and session.phase == "finishing":
        return EXIT_USAGE, (f"error: cannot write the results ({msg}); {stop}; free some space "
                            "or give another out=")
    if isinstance(exc, MemoryError):
        return EXIT_INTERNAL, f"error: out of memory{where}; {stop}"
    return EXIT_INTERNAL, (f"error: internal error {type(exc).__name__}: {msg}{where}; {stop}; "
                           "please report it (ENS3_MJ_DEBUG=1 shows the traceback)")


def say(text: str, stream: TextIO | None = None) -> None:
    """Write `text` (plus a newline) and flush; a reader that went away is not an error."""
    stream = sys.stdout if stream is None else stream
    try:
        stream.write(text if text.endswith("\n") else text + "\n")
        stream.flush()
    except BrokenPipeError:
        # `... | head`: send the rest to /dev/null so the flush at exit cannot fail either.
        with contextlib.suppress(OSError, ValueError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stream.fileno())
            os.close(devnull)


@contextlib.contextmanager
def _command_guard(process: bool) -> Iterator[None]:
    """Termination signals handled, and the package's log records kept off stderr: the one
    stderr line carries what they say (stop failures, unstable rollouts), so they must not add
    lines of their own, whatever handlers an imported library installed."""
    pkg = logging.getLogger("ens3_mj")
    quiet = logging.NullHandler()
    propagate = pkg.propagate
    pkg.addHandler(quiet)
    pkg.propagate = False
    with termination_signals(then_ignore=process), contextlib.ExitStack() as stack:
        stack.callback(pkg.removeHandler, quiet)
        stack.callback(setattr, pkg, "propagate", propagate)
        yield


def run_command(main: Callable[[list[str], Session], int], argv: list[str],
                process: bool = False) -> int:
    """Run `main(argv, session)` under `termination_signals`; map how it ended to an exit code
    and at most one stderr line (see EXIT_CODES), through errors.run_guarded with transfer's
    hooks. `process`: the caller exits with the code next, so signals stay ignored after it."""
    session = Session()

    def describe_exit(exc: BaseException) -> tuple[int, str]:
        code, line = describe(exc, session)  # every way out gets its line and code
        if code == EXIT_INTERNAL and os.environ.get("ENS3_MJ_DEBUG"):
            import traceback

            traceback.print_exception(exc)
        return code, line

    return run_guarded(lambda args: main(args, session), argv,
                       guard=lambda: _command_guard(process), describe=describe_exit,
                       report=lambda line: say(line, sys.stderr))


# -- keys and --help ---------------------------------------------------------------------------

def render_help(usage: str, about: str, keys: Sequence[Key], exit_codes: bool = True) -> str:
    """A help page: usage, what it does, every key with its default and one line, exit codes."""
    lines = [f"usage: {usage}", "", about.strip(), "", key_table(keys)]
    if exit_codes:
        lines += ["", "exit codes:"]
        lines += [f"  {code:>3}  {text}" for code, text in EXIT_CODES]
    return "\n".join(lines)
