"""The P3-DX preset against the facts file (advrob_facts.md, sections 1, 2 and 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.robot import P3DX_ENCODER_TICKS_PER_WHEEL_REV

# (alpha, beta) Euler angles of the 16 sensors as simxGetObjectOrientation returns them.
EULER = [
    (-math.pi / 2, 0.0),
    (-math.pi / 2, 0.6981),
    (-math.pi / 2, 1.0472),
    (-math.pi / 2, 1.3963),
    (math.pi / 2, 1.3963),
    (math.pi / 2, 1.0472),
    (math.pi / 2, 0.6981),
    (math.pi / 2, 0.0),
    (math.pi / 2, 0.0),
    (1.5711, -0.6985),
    (1.5714, -1.0472),
    (1.5728, -1.3955),
    (-1.5728, -1.3955),
    (-1.5714, -1.0472),
    (-math.pi / 2, -0.6981),
    (-math.pi / 2, 0.0),
]
TABLE_BEAMS = [90, 50, 30, 10, -10, -30, -50, -90, -90, -130, -150, -170, 170, 150, 130, 90]


def test_dimensions(robot):
    assert robot.wheel_radius_m == 0.0975
    assert robot.track_m == 0.331
    assert robot.max_wheel_speed_rad_s == 12.0
    assert robot.axle_offset_m == 0.0445
    assert robot.footprint_m == (0.519, 0.415)
    assert robot.max_speed_m_s == pytest.approx(1.17)
    assert P3DX_ENCODER_TICKS_PER_WHEEL_REV == 19150


def test_sonar_beams_follow_the_euler_angles(robot):
    # Beam direction in the robot frame is (sin b, -sin a cos b, cos a cos b) (facts, section 2).
    for i, (a, b) in enumerate(EULER):
        yaw = math.degrees(math.atan2(-math.sin(a) * math.cos(b), math.sin(b)))
        assert abs((yaw - math.degrees(robot.sonar_yaw[i]) + 180) % 360 - 180) < 0.1
    assert np.allclose(np.degrees(robot.sonar_yaw), TABLE_BEAMS)


def test_sonar_positions(robot):
    xy = robot.sonar_xy
    assert xy.shape == (16, 2)
    assert np.allclose(xy[0], [0.1064, 0.1382]) and np.allclose(xy[15], [-0.1103, 0.1382])
    assert np.all(xy[:8, 0] > 0) and np.all(xy[8:, 0] < 0)  # 8 front, 8 rear
    assert xy[2, 1] == 0.0831 and xy[5, 1] == -0.0785  # the model's small asymmetry is kept
    # All sonars sit inside the footprint.
    assert np.all(np.abs(xy[:, 0]) < 0.2595) and np.all(np.abs(xy[:, 1]) < 0.2075)
