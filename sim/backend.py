"""The robot backend interface: what the pipeline sees of a robot, simulated or real.

A backend takes wheel-speed commands and returns one ``SensorFrame`` per control period. The
built-in ``sim.simulator.Simulator`` implements it; a CoppeliaSim backend can implement the
same two methods.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class SensorFrame:
    """Everything a robot reports after one control period.

    Attributes:
        t: time since the start [s].
        wheel_angles: cumulative wheel rotation angles ``[left, right]`` [rad], 0 at the start
            (CoppeliaSim's encoder convention; quantised to ticks if the backend says so).
        sonar_ranges: the 16 readings (S,) [m], ``inf`` when there is no echo.
        true_pose: reference-point pose ``[x, y, theta]`` in the world frame, or None when the
            backend has no ground truth. Only evaluation may use it.
        collided: True if the robot is in contact with an obstacle this period.
        contacts: names of the bodies touched, when ``collided``.
    """

    t: float
    wheel_angles: np.ndarray
    sonar_ranges: np.ndarray
    true_pose: np.ndarray | None = None
    collided: bool = False
    contacts: tuple[str, ...] = field(default=())


class Backend(Protocol):
    """A robot that can be stepped at a fixed control period ``dt``.

    ``collisions`` counts contact events so far; ``fault_events`` queues ``(t, text)`` of
    faults the backend injected (the pipeline logs and empties it)."""

    dt: float
    collisions: int
    fault_events: list[tuple[float, str]]

    def reset(self) -> SensorFrame:
        """Put the robot at its start and return the frame at t = 0."""
        ...

    def step(self, wheel_cmd: np.ndarray) -> SensorFrame:
        """Apply ``[left, right]`` wheel speed requests [rad/s] for one period; return the frame."""
        ...

    def close(self) -> None:
        """Release what the robot holds (a connection); the run calls it at the end."""
        ...
