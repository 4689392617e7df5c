"""Khepera I/II BIOS serial protocol client on pyserial (8N2, ASCII, one command in flight).

Framing (docs/transfer.md, "Protocol subset" and "Sources"; docs/reference/khepera.md section 6):
the host writes an upper-case letter, optional comma-separated integers and CR; the robot answers
the same letter in lower case,
comma-separated values and CR LF, or ``z,<text>`` when it rejects the command. The protocol has
no checksum or sequence number, so the client defends itself the way existing clients do
(RoadNarrows, Khepera Simulator, Edinburgh helpers): drain stale input before every command,
check the reply letter and field count strictly, and retry a few times on silence or garbage.
"""

from __future__ import annotations

import logging
import operator
import re
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import serial

from ens3_mj.errors import UserError

log = logging.getLogger(__name__)

BITS_PER_CHAR = 11  # 1 start + 8 data + 2 stop bits (8N2)
SUPPORTED_BAUDS = (9600, 19200, 38400, 57600, 115200)
MAX_SPEED = 127
SENSOR_MAX = 1023
_INT32 = (-(2**31), 2**31 - 1)
_INT_RE = re.compile(r"-?[0-9]+\Z")
_VERSION_RE = re.compile(r"[A-Za-z0-9_.+-]+\Z")
_MAX_REPLY = 256  # longest line we read before calling the reply garbage

# Longest request / reply (characters, terminators included) per command letter; used for the
# link budget. Requests end in CR, replies in CR LF.
REQUEST_CHARS: dict[str, int] = {
    "A": 20,  # A,32767,32767,32767\r
    "B": 2,
    "D": 12,  # D,-127,-127\r
    "E": 2,
    "G": 26,  # G,-2147483648,-2147483648\r
    "H": 2,
    "J": 26,  # J,32767,32767,32767,32767\r
    "K": 2,
    "L": 6,  # L,1,2\r
    "N": 2,
    "O": 2,
}
REPLY_CHARS: dict[str, int] = {
    "A": 3,
    "B": 24,  # b,5.02,5.01\r\n and longer version strings
    "D": 3,  # d\r\n
    "E": 13,  # e,-127,-127\r\n
    "G": 3,
    "H": 27,  # h,-2147483648,-2147483648\r\n
    "J": 3,
    "K": 45,  # k + 6 fields of up to 6 characters
    "L": 3,
    "N": 43,  # n, + 8 x 4 digits + 7 commas + \r\n
    "O": 43,
}


class KheperaError(Exception):
    """Anything that went wrong talking to a Khepera."""


class KheperaPortError(KheperaError, UserError):
    """The serial port could not be opened (wrong path, busy, no permission): a user fix."""


class KheperaLinkError(KheperaError):
    """The port failed under us (unplugged adapter, closed pty); not worth retrying."""


class KheperaTimeout(KheperaError):
    """No complete reply within the timeout, after all retries."""


class KheperaReplyError(KheperaError):
    """Replies kept coming back malformed (wrong letter, wrong field count, garbage)."""


class KheperaCommandError(KheperaError):
    """The robot answered ``z,...``: it understood the line and rejected it (not retried)."""

    def __init__(self, message: str, robot_text: str) -> None:
        super().__init__(message)
        self.robot_text = robot_text


class MotionStatus(NamedTuple):
    """Reply of K: per wheel, target-reached flag, control mode and position error."""

    target_left: int
    mode_left: int
    error_left: int
    target_right: int
    mode_right: int
    error_right: int


@dataclass
class ClientStats:
    """Counters a caller can log after a run to see how healthy the link was."""

    commands: int = 0
    attempts: int = 0
    timeouts: int = 0
    bad_replies: int = 0
    command_errors: int = 0
    drained_bytes: int = 0
    last_round_trip_s: float = 0.0
    round_trips_s: list[float] = field(default_factory=list)


class _Retry(Exception):
    """Internal: this attempt failed in a way worth retrying."""

    def __init__(self, reason: str, received: bytes, timeout: bool, stale: bool = False) -> None:
        super().__init__(reason)
        self.reason = reason
        self.received = received
        self.timeout = timeout
        self.stale = stale  # a well-formed line for another command: more may be queued


def link_seconds(baud: int, chars: int) -> float:
    """Time to move `chars` characters at `baud` with 8N2 framing (11 bits per character)."""
    return chars * BITS_PER_CHAR / baud


def command_chars(commands: Sequence[str]) -> int:
    """Worst-case request + reply characters for a sequence of command letters."""
    total = 0
    for letter in commands:
        key = letter.upper()
        if key not in REQUEST_CHARS:
            raise ValueError(f"no size estimate for Khepera command {letter!r}")
        total += REQUEST_CHARS[key] + REPLY_CHARS[key]
    return total


def round_trip_seconds(baud: int, commands: Sequence[str], turnaround_s: float = 0.0) -> float:
    """Estimated wire time of one request/reply per command letter, e.g. ``["N", "O", "D"]``.

    Only transmission time is modelled (plus an optional per-command robot turnaround); it is
    the lower bound that decides whether a control period can fit the link at all.
    """
    return link_seconds(baud, command_chars(commands)) + turnaround_s * len(commands)


def _as_int(value: object, name: str) -> int:
    if isinstance(value, bool):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    try:
        return operator.index(value)  # type: ignore[arg-type]
    except TypeError:
        raise TypeError(f"{name} must be an integer, got {value!r}") from None


def _checked(value: object, name: str, lo: int, hi: int) -> int:
    v = _as_int(value, name)
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in {lo}..{hi}, got {v}")
    return v


class KheperaClient:
    """Talks the Khepera I/II BIOS protocol over one serial port, one command at a time.

    `port` is a device path (``/dev/ttyUSB0``), a pyserial URL (``spy:///dev/pts/5?file=x.txt``
    logs the traffic), or an already-configured pyserial port object, which is wrapped as is
    (its timeout is set to `timeout`; the client closes only ports it opened itself).
    `retries` is the number of extra attempts after the first one.
    """

    def __init__(
        self,
        port: str | serial.SerialBase,
        baud: int = 38400,
        timeout: float = 0.3,
        retries: int = 3,
        write_timeout: float = 2.0,
    ) -> None:
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        if timeout is None or timeout <= 0:
            raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
        self.baud = int(baud)
        self.timeout = float(timeout)
        self.retries = int(retries)
        self.stats = ClientStats()
        self._lock = threading.RLock()
        self._recent: deque[str] = deque(maxlen=8)  # letters sent lately, to name late replies
        if isinstance(port, str):
            self.port_name = port
            self._owns_port = True
            self._ser = self._open(port, write_timeout)
        else:
            self._ser = port
            self._owns_port = False
            self.port_name = str(getattr(port, "port", None) or getattr(port, "name", port))
            if not port.is_open:
                port.open()
            port.timeout = self.timeout
            self.baud = int(getattr(port, "baudrate", baud) or baud)
        self._drain()  # whatever was on the line before we came is not ours (flush on open)

    def _open(self, port: str, write_timeout: float) -> serial.SerialBase:
        settings = dict(
            baudrate=self.baud,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_TWO,
            timeout=self.timeout,
            write_timeout=write_timeout,
            xonxoff=False,
            rtscts=False,
            dsrdtr=False,
        )
        try:
            if "://" in port:
                return serial.serial_for_url(port, **settings)
            return serial.Serial(port, exclusive=True, **settings)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise KheperaPortError(
                f"cannot open serial port {port!r} at {self.baud} baud ({exc}); check the port "
                "path (ls /dev/ttyUSB* /dev/ttyS*), that no other program holds it, and your "
                "permission (group dialout)"
            ) from exc

    # -- lifecycle -----------------------------------------------------------------------------

    @property
    def is_open(self) -> bool:
        return bool(self._ser.is_open)

    def close(self) -> None:
        """Close the port if this client opened it."""
        if self._owns_port and self._ser.is_open:
            self._ser.close()

    def __enter__(self) -> KheperaClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"KheperaClient({self.port_name!r}, baud={self.baud})"

    # -- core transaction ----------------------------------------------------------------------

    def _drain(self) -> bytes:
        """Throw away stale input (late replies, boot banner, noise) so it can't pose as a reply."""
        got = b""
        try:
            waiting = self._ser.in_waiting
            if waiting:
                got += self._ser.read(waiting)
            self._ser.reset_input_buffer()
            waiting = self._ser.in_waiting
            if waiting:
                got += self._ser.read(waiting)
        except (serial.SerialException, OSError) as exc:
            raise KheperaLinkError(f"serial port {self.port_name} failed: {exc}") from exc
        if got:
            self.stats.drained_bytes += len(got)
            log.debug("drained %d stale bytes from %s: %r", len(got), self.port_name, got[:80])
        return got

    def _settle(self) -> None:
        """After a reply meant for another command, wait until the line is quiet for one timeout.

        Replies to commands we already gave up on may still be queued in the robot; resending at
        once would read them one by one and never catch up. Capped at four timeouts.
        """
        deadline = time.monotonic() + 4 * self.timeout
        got = 0
        try:
            while time.monotonic() < deadline:
                chunk = self._ser.read(max(1, self._ser.in_waiting))
                if not chunk:
                    break
                got += len(chunk)
        except (serial.SerialException, OSError) as exc:
            raise KheperaLinkError(f"serial port {self.port_name} failed: {exc}") from exc
        self.stats.drained_bytes += got

    def command(
        self,
        letter: str,
        *args: int,
        fields: int | None = None,
        integers: bool = False,
        retries: int | None = None,
    ) -> list[str]:
        """Send one command and return the reply's fields (the text after ``letter,``).

        `fields` / `integers` make the reply check strict; a reply that fails it is retried like
        a timeout. ``z,...`` raises KheperaCommandError at once: the robot heard us and said no.
        """
        return self._transact(letter, args, fields, _INT_RE if integers else None, retries, None)

    def _transact(
        self,
        letter: str,
        args: Sequence[int],
        fields: int | None,
        field_re: re.Pattern[str] | None,
        retries: int | None,
        value_range: tuple[int, int] | None,
    ) -> list[str]:
        if not (isinstance(letter, str) and len(letter) == 1 and letter.isascii()
                and letter.isalpha()):
            raise ValueError(f"a Khepera command is one letter A-Z, got {letter!r}")
        cmd = letter.upper()
        int_args = [_as_int(a, f"argument {i} of {cmd}") for i, a in enumerate(args)]
        request = ",".join([cmd, *map(str, int_args)])
        wire = (request + "\r").encode("ascii")
        tries = 1 + (self.retries if retries is None else retries)
        last: _Retry | None = None
        with self._lock:
            self.stats.commands += 1
            self._recent.append(cmd)
            for attempt in range(tries):
                self._drain()
                self.stats.attempts += 1
                t0 = time.monotonic()
                try:
                    self._ser.write(wire)
                    raw = self._ser.read_until(b"\n", _MAX_REPLY)
                except serial.SerialTimeoutException as exc:
                    raise KheperaTimeout(
                        f"writing {request!r} to {self.port_name} timed out ({exc}); the port "
                        "is not draining: check the cable and the robot's power"
                    ) from exc
                except (serial.SerialException, OSError) as exc:
                    raise KheperaLinkError(
                        f"serial port {self.port_name} failed during {request!r}: {exc}"
                    ) from exc
                try:
                    values = self._parse(cmd, request, raw, fields, field_re, value_range)
                except _Retry as why:
                    last = why
                    if why.timeout:
                        self.stats.timeouts += 1
                    else:
                        self.stats.bad_replies += 1
                    log.debug("%s attempt %d/%d on %s: %s", request, attempt + 1, tries,
                              self.port_name, why.reason)
                    if why.stale:
                        self._settle()
                    continue
                dt = time.monotonic() - t0
                self.stats.last_round_trip_s = dt
                if len(self.stats.round_trips_s) < 10000:
                    self.stats.round_trips_s.append(dt)
                return values
        assert last is not None
        plural = "s" if tries > 1 else ""
        what = f"after {tries} attempt{plural} (timeout {self.timeout:.2f} s each)"
        if last.timeout:
            none = "no reply" if not last.received else "only an incomplete reply (no line end)"
            raise KheperaTimeout(
                f"{none} to {request!r} from {self.port_name} {what}; last received "
                f"{last.received!r}; check the cable, the baud rate ({self.baud}) and that the "
                "robot is switched on in serial mode"
            )
        raise KheperaReplyError(
            f"bad reply to {request!r} from {self.port_name} {what}: {last.reason}; last "
            f"received {last.received!r}; check the baud rate ({self.baud}) and the cable"
        )

    def _parse(
        self,
        cmd: str,
        request: str,
        raw: bytes,
        fields: int | None,
        field_re: re.Pattern[str] | None,
        value_range: tuple[int, int] | None,
    ) -> list[str]:
        if not raw:
            raise _Retry("no reply", raw, timeout=True)
        if not raw.endswith(b"\n"):
            if len(raw) >= _MAX_REPLY:
                raise _Retry("reply too long", raw, timeout=False)
            raise _Retry("incomplete reply (no line end before the timeout)", raw, timeout=True)
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            raise _Retry("non-ASCII bytes in reply", raw, timeout=False) from None
        text = text[:-1]
        if text.endswith("\r"):
            text = text[:-1]
        parts = text.split(",")
        if parts[0] == "z":
            robot_text = text[2:]
            self.stats.command_errors += 1
            raise KheperaCommandError(
                f"robot on {self.port_name} rejected {request!r}: {robot_text!r}", robot_text
            )
        expected = cmd.lower()
        if parts[0] != expected:
            reason = f"expected a reply starting with {expected!r}"
            if parts[0].upper() in self._recent:
                reason += (
                    f" (looks like a late reply to an earlier {parts[0].upper()!r} command: the "
                    f"robot may answer slower than the {self.timeout:.2f} s timeout; raise it)"
                )
            raise _Retry(reason, raw, timeout=False, stale=True)
        values = parts[1:]
        if fields is not None and len(values) != fields:
            raise _Retry(f"expected {fields} fields, got {len(values)}", raw, timeout=False)
        if field_re is not None and not all(field_re.match(v) for v in values):
            what = "non-integer" if field_re is _INT_RE else "malformed"
            raise _Retry(f"{what} field", raw, timeout=False)
        if value_range is not None:
            lo, hi = value_range
            if not all(lo <= int(v) <= hi for v in values):
                # Only line noise produces e.g. a 5-digit proximity value: retry it.
                raise _Retry(f"value outside {lo}..{hi}", raw, timeout=False)
        return values

    def _ints(
        self,
        letter: str,
        *args: int,
        n: int,
        retries: int | None = None,
        value_range: tuple[int, int] | None = None,
    ) -> list[int]:
        values = self._transact(letter, args, n, _INT_RE, retries, value_range)
        return [int(v) for v in values]

    def _sensors(self, letter: str) -> np.ndarray:
        return np.array(self._ints(letter, n=8, value_range=(0, SENSOR_MAX)), dtype=np.int64)

    # -- typed commands ------------------------------------------------------------------------

    def versions(self) -> tuple[str, str]:
        """B: BIOS and protocol versions, e.g. ('5.02', '5.01'); a cheap liveness check."""
        bios, proto = self._transact("B", (), 2, _VERSION_RE, None, None)
        return bios, proto

    def set_speeds(self, left: int, right: int) -> None:
        """D: wheel speeds in pulses / 10 ms, each -127..127."""
        lv = _checked(left, "left speed", -MAX_SPEED, MAX_SPEED)
        rv = _checked(right, "right speed", -MAX_SPEED, MAX_SPEED)
        self._ints("D", lv, rv, n=0)

    def read_speeds(self) -> tuple[int, int]:
        """E: instantaneous wheel speeds in pulses / 10 ms."""
        left, right = self._ints("E", n=2)
        return left, right

    def set_position(self, left: int, right: int) -> None:
        """G: set the wheel position counters (pulses)."""
        lv = _checked(left, "left position", *_INT32)
        rv = _checked(right, "right position", *_INT32)
        self._ints("G", lv, rv, n=0)

    def read_position(self) -> tuple[int, int]:
        """H: wheel position counters in pulses (1/12 mm)."""
        left, right = self._ints("H", n=2)
        return left, right

    def set_led(self, led: int, action: int) -> None:
        """L: LED 0/1; action 0 off, 1 on, 2 toggle (toggle is not retried: not idempotent)."""
        n = _checked(led, "led", 0, 1)
        a = _checked(action, "led action", 0, 2)
        self._ints("L", n, a, n=0, retries=0 if a == 2 else None)

    def read_proximity(self) -> np.ndarray:
        """N: the 8 proximity readings, 0..1023, higher = closer."""
        return self._sensors("N")

    def read_light(self) -> np.ndarray:
        """O: the 8 ambient light readings, ~500 dark, lower = brighter."""
        return self._sensors("O")

    def motion_status(self) -> MotionStatus:
        """K: per-wheel target flag, control mode and position error."""
        return MotionStatus(*self._ints("K", n=6))

    def set_speed_pid(self, kp: int, ki: int, kd: int) -> None:
        """A: speed controller gains (BIOS default 3800, 800, 100)."""
        self._ints("A", _as_int(kp, "kp"), _as_int(ki, "ki"), _as_int(kd, "kd"), n=0)

    def set_profile(self, max_left: int, acc_left: int, max_right: int, acc_right: int) -> None:
        """J: position-mode speed / acceleration profile (BIOS default 20, 64, 20, 64)."""
        args = [_as_int(v, name) for v, name in ((max_left, "max_left"), (acc_left, "acc_left"),
                                                 (max_right, "max_right"),
                                                 (acc_right, "acc_right"))]
        self._ints("J", *args, n=0)
