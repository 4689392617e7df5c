"""The Khepera end of the wire on a real pseudo-terminal, to test the serial path byte for byte.

`KheperaEmulator` opens a pty, serves the master side from a daemon thread and answers the
Khepera I/II BIOS commands from any `Robot` (a fixed in-test robot, or the MuJoCo `SimRobot`).
Each reply is delayed by the wire time of request + reply at the configured baud rate (11 bits
per character, 8N2), so control loops see realistic timing. `Faults` injects the failures a
real link shows: lost replies, line noise, stale lines, a robot that stops answering.

Run ``python -m ens3_mj.transfer.emulator`` to get a pty path serving a `StaticRobot`, and point
any Khepera client at it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import re
import select
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ens3_mj.transfer.interface import Robot
from ens3_mj.transfer.protocol import BITS_PER_CHAR, MAX_SPEED, SENSOR_MAX

BIOS_VERSION = "5.02"
PROTOCOL_VERSION = "ens3mj"  # B answers "b,5.02,ens3mj": BIOS-like first field, "this is us" second
PROTOCOL_ERROR = "z,Protocol error"
UNKNOWN_COMMAND = "z,Unknown command"
INTERNAL_ERROR = "z,Internal error"
_INT_RE = re.compile(r"-?[0-9]+\Z")
_INT32 = (-(2**31), 2**31 - 1)
_LINE_MAX = 128  # a line longer than this without terminator is noise; drop it


@dataclass
class Faults:
    """Link failures to inject; all probabilities are per reply, drawn from a seeded RNG.

    `stall_after`: after that many command lines the robot goes silent for `stall_seconds`
    (commands are logged but neither executed nor answered), then resumes; it stalls once.
    `stale_prob`: send the previous reply again just before the real one (a left-over line).
    `rewrite`: a hook ``(command_line, reply) -> reply | None`` for scripted misbehaviour in
    tests (None drops the reply); it runs after the random faults.
    """

    drop_prob: float = 0.0
    garble_prob: float = 0.0
    stale_prob: float = 0.0
    stall_after: int | None = None
    stall_seconds: float = 1.0
    rewrite: Callable[[str, str], str | None] | None = None

    def __post_init__(self) -> None:
        for name in ("drop_prob", "garble_prob", "stale_prob"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:  # also refuses NaN
                raise ValueError(f"{name} must be a probability in 0..1, got {p}")
        if not 0.0 <= self.stall_seconds < float("inf"):
            raise ValueError(f"stall_seconds must be finite and >= 0, got {self.stall_seconds}")


@dataclass
class EmulatorStats:
    """What the emulator did, for tests and for judging a fault-injection run."""

    commands: int = 0
    replies: int = 0
    dropped: int = 0
    garbled: int = 0
    stale: int = 0
    stalled: int = 0
    errors: int = 0
    robot_errors: list[str] = field(default_factory=list)


class StaticRobot:
    """A minimal `Robot`: fixed sensor arrays, recorded speed commands, integrated odometry.

    Enough to exercise the protocol and the control loop without MuJoCo.
    """

    def __init__(
        self,
        proximity: np.ndarray | list[int] | None = None,
        light: np.ndarray | list[int] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.proximity = np.asarray(
            proximity if proximity is not None else [10, 20, 30, 1023, 0, 5, 6, 7], dtype=np.int64
        )
        self.light = np.asarray(
            light if light is not None else [500, 499, 450, 50, 300, 480, 490, 500], dtype=np.int64
        )
        self.speeds: tuple[int, int] = (0, 0)
        self.speed_commands: list[tuple[int, int]] = []
        self.stops = 0
        self._clock = clock
        self._odo = [0.0, 0.0]
        self._t = clock()

    def _integrate(self) -> None:
        now = self._clock()
        dt_10ms = (now - self._t) / 0.01
        self._t = now
        self._odo[0] += self.speeds[0] * dt_10ms
        self._odo[1] += self.speeds[1] * dt_10ms

    def read_proximity(self) -> np.ndarray:
        return self.proximity.copy()

    def read_light(self) -> np.ndarray:
        return self.light.copy()

    def set_speeds(self, left: int, right: int) -> None:
        self._integrate()
        self.speeds = (int(left), int(right))
        self.speed_commands.append(self.speeds)

    def read_speeds(self) -> tuple[int, int]:
        return self.speeds

    def read_odometry(self) -> tuple[int, int]:
        self._integrate()
        return int(round(self._odo[0])), int(round(self._odo[1]))

    def set_odometry(self, left: int, right: int) -> None:
        self._integrate()
        self._odo = [float(left), float(right)]

    def stop(self) -> None:
        self.stops += 1
        self.set_speeds(0, 0)


class KheperaEmulator:
    """Serve the Khepera I/II protocol on a pty for a `Robot`; see the module docstring."""

    def __init__(
        self,
        robot: Robot,
        baud: int = 38400,
        faults: Faults | None = None,
        seed: int = 0,
        latency_s: float = 0.0,
    ) -> None:
        if baud <= 0:
            raise ValueError(f"baud must be positive, got {baud}")
        self.robot = robot
        self.baud = baud
        self.faults = faults if faults is not None else Faults()
        self.latency_s = latency_s
        self.rng = random.Random(seed)
        self.log: list[str] = []
        self.stats = EmulatorStats()
        self.leds = [False, False]
        self.speed_pid = (3800, 800, 100)
        self.profile = (20, 64, 20, 64)
        self.port: str | None = None
        self._log_lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master: int | None = None
        self._slave: int | None = None
        self._stall_until: float | None = None
        self._last_reply: str | None = None

    # -- lifecycle -----------------------------------------------------------------------------

    def start(self) -> str:
        """Open the pty, start serving, return the device path a client should open."""
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)  # never block on a client that stopped reading
        self._master, self._slave = master, slave
        # We keep our slave fd open: otherwise the master reads EIO whenever no client is open.
        self.port = os.ttyname(slave)
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="khepera-emulator", daemon=True)
        self._thread.start()
        return self.port

    def stop(self) -> None:
        """Stop serving and close the pty."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = None

    def __enter__(self) -> KheperaEmulator:
        if self._thread is None:
            self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- inspection ----------------------------------------------------------------------------

    def commands(self) -> list[str]:
        """A copy of the received command lines (the live list is `self.log`)."""
        with self._log_lock:
            return list(self.log)

    def last_command(self) -> str | None:
        with self._log_lock:
            return self.log[-1] if self.log else None

    def inject(self, data: bytes) -> None:
        """Write unsolicited bytes to the client, e.g. a stale line or a boot banner."""
        self._write(data)

    def reply_seconds(self, request_line: str, reply: str) -> float:
        """Wire time of one exchange: request + CR and reply + CR LF at 11 bits per character."""
        chars = len(request_line) + 1 + len(reply) + 2
        return chars * BITS_PER_CHAR / self.baud + self.latency_s

    # -- serving -------------------------------------------------------------------------------

    def _serve(self) -> None:
        buf = bytearray()
        master = self._master
        assert master is not None
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([master], [], [], 0.05)
                if not ready:
                    continue
                data = os.read(master, 4096)
            except BlockingIOError:
                continue
            except OSError:
                if self._stop.is_set():
                    return
                time.sleep(0.01)
                continue
            buf += data
            while True:
                ends = [i for i in (buf.find(b"\r"), buf.find(b"\n")) if i >= 0]
                if not ends:
                    break
                i = min(ends)
                line = bytes(buf[:i])
                del buf[: i + 1]
                if line.strip():
                    self._handle(line.decode("ascii", errors="replace").strip())
                if self._stop.is_set():
                    return
            if len(buf) > _LINE_MAX:
                buf.clear()

    def _handle(self, line: str) -> None:
        with self._log_lock:
            self.log.append(line)
        self.stats.commands += 1
        f = self.faults
        now = time.monotonic()
        if f.stall_after is not None and self.stats.commands > f.stall_after:
            if self._stall_until is None:
                self._stall_until = now + f.stall_seconds
            if now < self._stall_until:
                self.stats.stalled += 1
                return
        reply = self._execute(line)
        delay = self.reply_seconds(line, reply)
        # Draw every random number every time, so one fault's outcome can't shift the others.
        r_drop, r_garble, r_stale = self.rng.random(), self.rng.random(), self.rng.random()
        out: str | None = reply
        if r_drop < f.drop_prob:
            out = None
            self.stats.dropped += 1
        elif r_garble < f.garble_prob:
            out = self._garble(reply)
            self.stats.garbled += 1
        if f.rewrite is not None and out is not None:
            out = f.rewrite(line, out)
            if out is None:
                self.stats.dropped += 1
        stale = self._last_reply if r_stale < f.stale_prob else None
        self._last_reply = reply
        if self._stop.wait(delay):
            return
        if stale is not None:
            self.stats.stale += 1
            self._write((stale + "\r\n").encode("ascii", errors="replace"))
        if out is not None:
            self.stats.replies += 1
            self._write((out + "\r\n").encode("latin-1", errors="replace"))

    def _write(self, data: bytes) -> None:
        if self._master is None:
            return
        with self._write_lock:
            view = memoryview(data)
            while view:
                try:
                    n = os.write(self._master, view)
                except (BlockingIOError, OSError):
                    return  # nobody reads: a real robot's bytes would be lost on the wire too
                view = view[n:]

    def _garble(self, reply: str) -> str:
        """Corrupt a reply detectably: the protocol has no checksum, so digit-for-digit noise
        would pass unseen on a real link too and is not modelled."""
        chars = list(reply)
        kind = self.rng.randrange(4)
        if kind == 0 or len(chars) < 3:
            # wrong reply letter (never 'z', which would read as a genuine robot error)
            letters = [c for c in "abcdefghijklmnopqrstuvwxy" if c != chars[0]]
            chars[0] = self.rng.choice(letters)
        elif kind == 1:
            digits = [i for i, c in enumerate(chars) if c.isdigit()]
            i = self.rng.choice(digits) if digits else 0
            chars[i] = self.rng.choice("#?@*")
        elif kind == 2:
            commas = [i for i, c in enumerate(chars) if c == ","]
            if commas:
                del chars[self.rng.choice(commas)]
            else:
                chars.append(",7")
        else:
            chars.insert(self.rng.randrange(1, len(chars) + 1), "\xff")
        return "".join(chars)

    def _execute(self, line: str) -> str:
        letter = line[0]
        rest = line[1:]
        handler = _HANDLERS.get(letter)
        if handler is None:
            return UNKNOWN_COMMAND
        if rest and not rest.startswith(","):
            return PROTOCOL_ERROR
        parts = rest[1:].split(",") if rest else []
        if not all(_INT_RE.match(p) for p in parts):
            return PROTOCOL_ERROR
        nargs, ranges, fn = handler
        args = [int(p) for p in parts]
        if len(args) != nargs:
            return PROTOCOL_ERROR
        for a, (lo, hi) in zip(args, ranges, strict=True):
            if not lo <= a <= hi:
                return PROTOCOL_ERROR
        try:
            return fn(self, *args)
        except Exception as exc:  # the robot object failed: say so, keep serving
            self.stats.errors += 1
            self.stats.robot_errors.append(f"{line}: {exc!r}")
            return INTERNAL_ERROR

    # -- commands ------------------------------------------------------------------------------

    def _sensors(self, letter: str, values: np.ndarray) -> str:
        arr = np.asarray(values, dtype=float).reshape(-1)
        if arr.shape != (8,) or not np.all(np.isfinite(arr)):
            raise ValueError(f"robot returned {arr.shape} sensor values, need 8 finite ones")
        ints = np.clip(np.rint(arr), 0, SENSOR_MAX).astype(int)
        return ",".join([letter, *map(str, ints)])

    def _cmd_a(self, kp: int, ki: int, kd: int) -> str:
        self.speed_pid = (kp, ki, kd)
        return "a"

    def _cmd_b(self) -> str:
        return f"b,{BIOS_VERSION},{PROTOCOL_VERSION}"

    def _cmd_d(self, left: int, right: int) -> str:
        self.robot.set_speeds(left, right)
        return "d"

    def _cmd_e(self) -> str:
        left, right = self.robot.read_speeds()
        return f"e,{int(left)},{int(right)}"

    def _cmd_g(self, left: int, right: int) -> str:
        self.robot.set_odometry(left, right)
        return "g"

    def _cmd_h(self) -> str:
        left, right = self.robot.read_odometry()
        return f"h,{int(left)},{int(right)}"

    def _cmd_j(self, max_l: int, acc_l: int, max_r: int, acc_r: int) -> str:
        self.profile = (max_l, acc_l, max_r, acc_r)
        return "j"

    def _cmd_k(self) -> str:
        # Speed control only: no pending position move, mode 0, zero position error.
        return "k,1,0,0,1,0,0"

    def _cmd_l(self, led: int, action: int) -> str:
        self.leds[led] = (not self.leds[led]) if action == 2 else bool(action)
        return "l"

    def _cmd_n(self) -> str:
        return self._sensors("n", self.robot.read_proximity())

    def _cmd_o(self) -> str:
        return self._sensors("o", self.robot.read_light())


_S = (-MAX_SPEED, MAX_SPEED)
_ANY = (-(2**31), 2**31 - 1)
# letter -> (argument count, argument ranges, handler)
_HANDLERS: dict[str, tuple[int, tuple[tuple[int, int], ...], Callable[..., str]]] = {
    "A": (3, (_ANY, _ANY, _ANY), KheperaEmulator._cmd_a),
    "B": (0, (), KheperaEmulator._cmd_b),
    "D": (2, (_S, _S), KheperaEmulator._cmd_d),
    "E": (0, (), KheperaEmulator._cmd_e),
    "G": (2, (_INT32, _INT32), KheperaEmulator._cmd_g),
    "H": (0, (), KheperaEmulator._cmd_h),
    "J": (4, (_ANY, _ANY, _ANY, _ANY), KheperaEmulator._cmd_j),
    "K": (0, (), KheperaEmulator._cmd_k),
    "L": (2, ((0, 1), (0, 2)), KheperaEmulator._cmd_l),
    "N": (0, (), KheperaEmulator._cmd_n),
    "O": (0, (), KheperaEmulator._cmd_o),
}


def main(argv: list[str] | None = None) -> int:
    """Serve a StaticRobot on a pty until Ctrl-C, for trying clients without hardware."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baud", type=int, default=38400)
    parser.add_argument("--latency-ms", type=float, default=0.0)
    parser.add_argument("--drop", type=float, default=0.0, help="reply drop probability")
    parser.add_argument("--garble", type=float, default=0.0, help="reply garble probability")
    args = parser.parse_args(argv)
    emu = KheperaEmulator(StaticRobot(), baud=args.baud, latency_s=args.latency_ms / 1000,
                          faults=Faults(drop_prob=args.drop, garble_prob=args.garble))
    with emu:
        print(f"Khepera emulator on {emu.port} ({args.baud} baud 8N2); Ctrl-C to stop", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    print(f"served {emu.stats.commands} commands", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
