"""Wheel speeds from (v, omega) and back; saturation keeps the curvature."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from navigation.kinematics import (
    body_twist,
    saturate_twist,
    wheel_command,
    wheel_matrix,
    wheel_speeds,
)

speeds = st.floats(-3.0, 3.0, allow_nan=False)
rates = st.floats(-10.0, 10.0, allow_nan=False)


@given(v=speeds, omega=rates)
def test_round_trip(robot, v, omega):
    w = wheel_speeds(v, omega, robot)
    v2, omega2 = body_twist(w, robot)
    assert v2 == pytest.approx(v, abs=1e-12)
    assert omega2 == pytest.approx(omega, abs=1e-12)
    assert np.allclose(wheel_matrix(robot) @ [v, omega], w)


def test_hand_computed(robot):
    # Turning on the spot at 1 rad/s: each wheel runs at (L/2) / r = 0.1655 / 0.0975 rad/s.
    w = wheel_speeds(0.0, 1.0, robot)
    assert w == pytest.approx([-0.1655 / 0.0975, 0.1655 / 0.0975])
    assert wheel_speeds(0.0975, 0.0, robot) == pytest.approx([1.0, 1.0])


@given(v=speeds, omega=rates)
def test_saturation_keeps_curvature_and_limit(robot, v, omega):
    w = wheel_command(10 * v, 10 * omega, robot)
    assert np.max(np.abs(w)) <= robot.max_wheel_speed_rad_s + 1e-9
    v2, omega2 = body_twist(w, robot)
    if abs(v) > 1e-6 and abs(v2) > 1e-9:
        assert omega2 / v2 == pytest.approx(omega / v, rel=1e-9)
    if abs(v) > 1e-9:
        assert np.sign(v2) == np.sign(v)  # never reverses the direction


@given(v=speeds, omega=rates)
def test_twist_limits(v, omega):
    v2, omega2 = saturate_twist(v, omega, 0.5, 1.0)
    assert abs(v2) <= 0.5 + 1e-12 and abs(omega2) <= 1.0 + 1e-12
    if abs(v) > 1e-9 and abs(v2) > 1e-12:
        assert math.isclose(omega2 / v2, omega / v, rel_tol=1e-9)
