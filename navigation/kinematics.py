"""Differential-drive kinematics: wheel speeds from (v, omega) and back, with saturation.

(v, omega) is the twist of the wheel axle centre (the unicycle point). For a differential drive
the map u = H(q) (v, omega) does not depend on the pose q:

    [phi_dot_L]       1  [1  -L/2] [v    ]
    [phi_dot_R]  =  ---  [1  +L/2] [omega]
                     r

with r the wheel radius and L the full track (0.331 m on the P3-DX: the distance between the
wheels, not half of it). Saturation scales both wheels by the same factor, so the path
curvature omega / v is kept.
"""

from __future__ import annotations

import numpy as np

from sim.robot import RobotSpec


def wheel_matrix(robot: RobotSpec) -> np.ndarray:
    """H (2 x 2): wheel speeds [rad/s] = H @ (v [m/s], omega [rad/s])."""
    r, half = robot.wheel_radius_m, 0.5 * robot.track_m
    return np.array([[1.0, -half], [1.0, half]]) / r


def wheel_speeds(v: float, omega: float, robot: RobotSpec) -> np.ndarray:
    """``[left, right]`` wheel speeds [rad/s] for a twist (v [m/s], omega [rad/s])."""
    r, half = robot.wheel_radius_m, 0.5 * robot.track_m
    return np.array([(v - half * omega) / r, (v + half * omega) / r])


def body_twist(wheels: np.ndarray, robot: RobotSpec) -> tuple[float, float]:
    """(v [m/s], omega [rad/s]) of the axle centre for ``[left, right]`` wheel speeds [rad/s]."""
    r = robot.wheel_radius_m
    left, right = float(wheels[0]), float(wheels[1])
    return 0.5 * r * (left + right), r * (right - left) / robot.track_m


def saturate_wheels(wheels: np.ndarray, limit: float) -> np.ndarray:
    """Scale both wheel speeds by one factor so that neither exceeds ``limit`` [rad/s]."""
    peak = float(np.max(np.abs(wheels)))
    if peak <= limit:
        return np.asarray(wheels, dtype=float)
    return np.asarray(wheels, dtype=float) * (limit / peak)


def saturate_twist(
    v: float, omega: float, v_max: float | None, omega_max: float | None
) -> tuple[float, float]:
    """Scale (v, omega) by one factor so that |v| <= v_max and |omega| <= omega_max."""
    scale = 1.0
    if v_max is not None and abs(v) > v_max:
        scale = min(scale, v_max / abs(v))
    if omega_max is not None and abs(omega) > omega_max:
        scale = min(scale, omega_max / abs(omega))
    return v * scale, omega * scale


def wheel_command(
    v: float,
    omega: float,
    robot: RobotSpec,
    v_max: float | None = None,
    omega_max: float | None = None,
) -> np.ndarray:
    """Wheel speeds for (v, omega) within the twist limits and the robot's wheel limit,
    keeping the curvature."""
    v, omega = saturate_twist(v, omega, v_max, omega_max)
    return saturate_wheels(wheel_speeds(v, omega, robot), robot.max_wheel_speed_rad_s)
