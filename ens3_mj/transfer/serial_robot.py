"""`Robot` over a serial `KheperaClient`, so the controller loop drives a real Khepera unchanged."""

from __future__ import annotations

import math
import time

import numpy as np

from ens3_mj.transfer.protocol import (
    MAX_SPEED,
    KheperaClient,
    KheperaReplyError,
    KheperaTimeout,
)


class NonFiniteOutput(ValueError):
    """The controller asked for a NaN or infinite wheel speed: a broken genome, not a link fault."""


def clamp_speed(value: float, max_speed: int) -> int:
    """Round a (possibly float) speed to an integer in -max_speed..max_speed."""
    v = float(value)
    if not math.isfinite(v):
        raise NonFiniteOutput(f"wheel speed is {v}; the controller produced an invalid output "
                              "(NaN/inf)")
    return int(max(-max_speed, min(max_speed, round(v))))


class SerialRobot:
    """A Khepera I/II on a serial line, in Khepera units (see `Robot`).

    Speeds are clamped to +-`max_speed`. `stop()` keeps resending D,0,0 for up to
    `stop_deadline_s` seconds, because a stop is the one command that must get through.
    """

    def __init__(
        self, client: KheperaClient, max_speed: int = MAX_SPEED, stop_deadline_s: float = 1.0
    ) -> None:
        if not 0 <= max_speed <= MAX_SPEED:
            raise ValueError(f"max_speed must be in 0..{MAX_SPEED}, got {max_speed}")
        self.client = client
        self.max_speed = int(max_speed)
        self.stop_deadline_s = float(stop_deadline_s)
        # None until stop() runs; then whether the robot acknowledged D,0,0 (for the exit line)
        self.stop_acknowledged: bool | None = None
        self.driven = False  # a non-zero speed was sent (so an unacknowledged stop matters)

    @property
    def link_baud(self) -> int:
        """Baud rate of the link; `run_loop` uses it to check that the period fits the wire."""
        return self.client.baud

    def read_proximity(self) -> np.ndarray:
        return self.client.read_proximity()

    def read_light(self) -> np.ndarray:
        return self.client.read_light()

    def set_speeds(self, left: int, right: int) -> None:
        lv, rv = clamp_speed(left, self.max_speed), clamp_speed(right, self.max_speed)
        self.driven = self.driven or (lv, rv) != (0, 0)
        self.client.set_speeds(lv, rv)

    def read_speeds(self) -> tuple[int, int]:
        return self.client.read_speeds()

    def read_odometry(self) -> tuple[int, int]:
        return self.client.read_position()

    def set_odometry(self, left: int, right: int) -> None:
        self.client.set_position(left, right)

    def stop(self) -> None:
        """Send D,0,0 until acknowledged or `stop_deadline_s` has passed (then re-raise)."""
        deadline = time.monotonic() + self.stop_deadline_s
        self.stop_acknowledged = False
        while True:
            try:
                self.client.set_speeds(0, 0)
                self.stop_acknowledged = True
                return
            except (KheperaTimeout, KheperaReplyError):
                # Silence or noise may pass; a dead port or a rejection will not, so only
                # these two are retried.
                if time.monotonic() >= deadline:
                    raise

    def close(self) -> None:
        """Stop the robot, then close the client's port."""
        try:
            self.stop()
        finally:
            self.client.close()
