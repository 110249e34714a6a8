"""Wheel odometry: encoder increments to a pose increment with its covariance.

Siegwart & Nourbakhsh, 1st ed., section 5.2.4 (eq. 5.7-5.9). With Delta s_r, Delta s_l the
distances rolled by the wheels and b the track:

    Delta s = (Delta s_r + Delta s_l) / 2,   Delta theta = (Delta s_r - Delta s_l) / b
    phi = theta + Delta theta / 2
    x' = x + Delta s cos(phi),  y' = y + Delta s sin(phi),  theta' = theta + Delta theta

The wheel errors are independent with variances k_r |Delta s_r| and k_l |Delta s_l| [m^2].
The motion is integrated at the axle centre; the pose reported (and estimated) is the robot's
reference point, ``axle_offset_m`` behind it, so the increment is mapped between the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from sim.geometry import wrap_angle
from sim.robot import RobotSpec
from sim.strict import StrictModel


class OdometryConfig(StrictModel):
    """Noise model of the encoders (variance per metre rolled, per wheel)."""

    k_r_m: float = Field(1e-4, gt=0, description="right wheel variance per metre [m^2/m]")
    k_l_m: float = Field(1e-4, gt=0, description="left wheel variance per metre [m^2/m]")


@dataclass(frozen=True)
class AxleMotion:
    """Jacobians of one odometry step at the axle centre."""

    F_p: np.ndarray  # d(axle pose') / d(axle pose), 3 x 3
    F_rl: np.ndarray  # d(axle pose') / d(Delta s_r, Delta s_l), 3 x 2


def axle_step(axle: np.ndarray, ds_r: float, ds_l: float, track: float) -> np.ndarray:
    """Axle pose after the wheels roll ``ds_r``, ``ds_l`` [m] (eq. 5.7)."""
    ds, dth = 0.5 * (ds_r + ds_l), (ds_r - ds_l) / track
    phi = axle[2] + 0.5 * dth
    return np.array(
        [
            axle[0] + ds * math.cos(phi),
            axle[1] + ds * math.sin(phi),
            wrap_angle(float(axle[2] + dth)),
        ]
    )


def axle_jacobians(axle: np.ndarray, ds_r: float, ds_l: float, track: float) -> AxleMotion:
    """F_p and F_rl of eq. 5.9 at the axle centre."""
    ds, dth = 0.5 * (ds_r + ds_l), (ds_r - ds_l) / track
    phi = axle[2] + 0.5 * dth
    c, s = math.cos(phi), math.sin(phi)
    k = ds / (2.0 * track)
    F_p = np.array([[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]])
    F_rl = np.array(
        [
            [0.5 * c - k * s, 0.5 * c + k * s],
            [0.5 * s + k * c, 0.5 * s - k * c],
            [1.0 / track, -1.0 / track],
        ]
    )
    return AxleMotion(F_p, F_rl)


class Odometry:
    """Dead reckoning of the reference point from cumulative wheel angles, with covariance."""

    def __init__(
        self, robot: RobotSpec, cfg: OdometryConfig, pose: np.ndarray, cov: np.ndarray | None = None
    ):
        self.r = robot.wheel_radius_m
        self.b = robot.track_m
        self.d = robot.axle_offset_m
        self.cfg = cfg
        self.pose = np.asarray(pose, dtype=float).copy()
        self.cov = np.zeros((3, 3)) if cov is None else np.asarray(cov, dtype=float).copy()
        self._last: np.ndarray | None = None

    def increments(self, wheel_angles: np.ndarray) -> tuple[float, float]:
        """(Delta s_r, Delta s_l) [m] since the previous reading (0, 0 on the first)."""
        wheel_angles = np.asarray(wheel_angles, dtype=float)
        if self._last is None:
            self._last = wheel_angles.copy()
            return 0.0, 0.0
        d = (wheel_angles - self._last) * self.r
        self._last = wheel_angles.copy()
        return float(d[1]), float(d[0])

    def step(
        self, pose: np.ndarray, ds_r: float, ds_l: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference-point pose after the increments, F (3 x 3, d pose'/d pose) and the
        process noise Q (3 x 3) of the step."""
        return propagate(pose, ds_r, ds_l, self.b, self.d, self.cfg)

    def update(self, wheel_angles: np.ndarray) -> tuple[float, float]:
        """Integrate one encoder reading into ``pose`` and ``cov``; returns the wheel
        increments (Delta s_r, Delta s_l) [m] it used."""
        ds_r, ds_l = self.increments(wheel_angles)
        self.pose, F, Q = self.step(self.pose, ds_r, ds_l)
        self.cov = F @ self.cov @ F.T + Q
        return ds_r, ds_l


def propagate(
    pose: np.ndarray, ds_r: float, ds_l: float, track: float, offset: float, cfg: OdometryConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One odometry step of the reference point: (pose', F, Q).

    The reference point p and the axle a are related by a = p + d (cos, sin)(theta); the step
    is taken at the axle (eq. 5.7) and mapped back, and the Jacobians follow the chain rule.
    """
    c, s = math.cos(pose[2]), math.sin(pose[2])
    axle = np.array([pose[0] + offset * c, pose[1] + offset * s, pose[2]])
    axle2 = axle_step(axle, ds_r, ds_l, track)
    c2, s2 = math.cos(axle2[2]), math.sin(axle2[2])
    pose2 = np.array([axle2[0] - offset * c2, axle2[1] - offset * s2, axle2[2]])
    J = axle_jacobians(axle, ds_r, ds_l, track)
    A = np.array([[1.0, 0.0, -offset * s], [0.0, 1.0, offset * c], [0.0, 0.0, 1.0]])
    B = np.array([[1.0, 0.0, offset * s2], [0.0, 1.0, -offset * c2], [0.0, 0.0, 1.0]])
    F = B @ J.F_p @ A
    G = B @ J.F_rl
    Q = G @ np.diag([cfg.k_r_m * abs(ds_r), cfg.k_l_m * abs(ds_l)]) @ G.T
    return pose2, F, Q
