"""Wheel odometry: encoder increments to a pose increment with its covariance.

Siegwart & Nourbakhsh, 1st ed., section 5.2.4 (eq. 5.7-5.9). With Delta s_r, Delta s_l the
distances rolled by the wheels and b the track:

    Delta s = (Delta s_r + Delta s_l) / 2,   Delta theta = (Delta s_r - Delta s_l) / b
    phi = theta + Delta theta / 2
    x' = x + Delta s cos(phi),  y' = y + Delta s sin(phi),  theta' = theta + Delta theta

The wheel errors are independent with variances k_r |Delta s_r| and k_l |Delta s_l| [m^2].
The wheel radii and the track are the robot's nominal ones times calibration factors
(``OdometryConfig``; 1 by default, measured by ``python -m slam.calibrate``).
The motion is integrated at the axle centre; the pose reported (and estimated) is the robot's
reference point, ``axle_offset_m`` behind it, so the increment is mapped between the two.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import Field

from sim.geometry import wrap_angle
from sim.robot import RobotSpec
from sim.strict import StrictModel


class OdometryConfig(StrictModel):
    """Noise model of the encoders (variance per metre rolled, per wheel) and the calibration of
    the wheel radii and the track against the robot's nominal values."""

    k_r_m: float = Field(1e-4, gt=0, description="right wheel variance per metre [m^2/m]")
    k_l_m: float = Field(1e-4, gt=0, description="left wheel variance per metre [m^2/m]")
    radius_scale_left: float = Field(
        1.0, gt=0.9, lt=1.1, description="calibrated left wheel radius / nominal"
    )
    radius_scale_right: float = Field(1.0, gt=0.9, lt=1.1)
    track_scale: float = Field(1.0, gt=0.9, lt=1.1, description="calibrated track / nominal")
    glitch_speed_factor: float | None = Field(
        1.25,
        gt=1,
        description="an encoder increment faster than this times the wheels' top speed is a "
        "glitch (a count jump, not motion): the wheel's previous increment is used instead "
        "(None: every increment is taken as read; needs the reading period)",
    )

    def track_m(self, robot: RobotSpec) -> float:
        """The calibrated track [m]."""
        return robot.track_m * self.track_scale


class Odometry:
    """Dead reckoning of the reference point from cumulative wheel angles, with covariance."""

    def __init__(
        self,
        robot: RobotSpec,
        cfg: OdometryConfig,
        pose: np.ndarray,
        cov: np.ndarray | None = None,
        dt: float | None = None,
    ):
        """``dt``: the reading period [s], for the glitch test (none without it)."""
        self.r_left = robot.wheel_radius_m * cfg.radius_scale_left
        self.r_right = robot.wheel_radius_m * cfg.radius_scale_right
        self.b = cfg.track_m(robot)
        self.d = robot.axle_offset_m
        self.cfg = cfg
        self.pose = np.asarray(pose, dtype=float).copy()
        self.cov = np.zeros((3, 3)) if cov is None else np.asarray(cov, dtype=float).copy()
        self._last: np.ndarray | None = None
        self._last_d = np.zeros(2)  # the previous reading's wheel angle increments [rad]
        factor = cfg.glitch_speed_factor
        self.max_step_rad = (
            math.inf if factor is None or dt is None else factor * robot.max_wheel_speed_rad_s * dt
        )
        self.glitches: list[tuple[int, float]] = []  # (wheel: 0 left, 1 right; jump [rad])

    def increments(self, wheel_angles: np.ndarray) -> tuple[float, float]:
        """(Delta s_r, Delta s_l) [m] since the previous reading (0, 0 on the first). A wheel
        that turned faster than it can (``max_step_rad`` in one reading) had its count jump:
        its previous increment stands in, and the jump is appended to ``glitches``."""
        wheel_angles = np.asarray(wheel_angles, dtype=float)
        if self._last is None:
            self._last = wheel_angles.copy()
            return 0.0, 0.0
        d = wheel_angles - self._last
        self._last = wheel_angles.copy()
        for w in (0, 1):
            if abs(d[w]) > self.max_step_rad:
                self.glitches.append((w, float(d[w] - self._last_d[w])))
                d[w] = self._last_d[w]
        self._last_d = d
        return float(d[1] * self.r_right), float(d[0] * self.r_left)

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
    th = float(pose[2])
    c, s = math.cos(th), math.sin(th)
    ax, ay = pose[0] + offset * c, pose[1] + offset * s
    ds, dth = 0.5 * (ds_r + ds_l), (ds_r - ds_l) / track
    phi = th + 0.5 * dth
    cp, sp = math.cos(phi), math.sin(phi)
    th2 = wrap_angle(th + dth)
    c2, s2 = math.cos(th2), math.sin(th2)
    pose2 = np.array([ax + ds * cp - offset * c2, ay + ds * sp - offset * s2, th2])
    # F = B F_p A and G = B F_rl with A = d axle / d pose, F_p and F_rl of eq. 5.9 at the
    # axle, B = d pose' / d axle'; A, F_p and B are identities but for their third columns.
    F = np.array(
        [
            [1.0, 0.0, -offset * s - ds * sp + offset * s2],
            [0.0, 1.0, offset * c + ds * cp - offset * c2],
            [0.0, 0.0, 1.0],
        ]
    )
    k = ds / (2.0 * track)
    g0, g1 = offset * s2 / track, -offset * c2 / track
    G = np.array(
        [
            [0.5 * cp - k * sp + g0, 0.5 * cp + k * sp - g0],
            [0.5 * sp + k * cp + g1, 0.5 * sp - k * cp - g1],
            [1.0 / track, -1.0 / track],
        ]
    )
    q = np.array([cfg.k_r_m * abs(ds_r), cfg.k_l_m * abs(ds_l)])
    Q = (G * q) @ G.T
    return pose2, F, Q
