"""One robot interface for simulation and serial, so a controller loop runs unchanged on either.

All values are in Khepera units: proximity 0..1023 (higher = closer), ambient light
~500 dark .. ~50 bright, wheel speeds in pulses per 10 ms (integers, +-127), odometry in
pulses (1/12 mm).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Robot(Protocol):
    """What a controller loop needs from a Khepera, real or simulated."""

    def read_proximity(self) -> np.ndarray:
        """8 proximity readings (int, 0..1023), sensor order 0 = left ... 5 = right, 6/7 rear."""
        ...

    def read_light(self) -> np.ndarray:
        """8 ambient light readings (int, ~500 dark, lower = brighter)."""
        ...

    def set_speeds(self, left: int, right: int) -> None:
        """Set wheel speeds in pulses / 10 ms."""
        ...

    def read_speeds(self) -> tuple[int, int]:
        """Instantaneous wheel speeds in pulses / 10 ms."""
        ...

    def read_odometry(self) -> tuple[int, int]:
        """Wheel position counters in pulses (1/12 mm)."""
        ...

    def set_odometry(self, left: int, right: int) -> None:
        """Set the wheel position counters."""
        ...

    def stop(self) -> None:
        """Stop both wheels (D,0,0 on a real robot)."""
        ...
