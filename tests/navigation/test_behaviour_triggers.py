"""Sonar triggers of the behaviours with ``confirm_steps``: one false echo or one lost echo
cannot fire them; a condition that holds does, that many periods later."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navigation.behaviours import FRONT, LEFT_FRONT, LEFT_REAR, ApproachWall, WallFollow

INF = np.inf
POSE = np.zeros(3)


def _ring(front: float = INF, left: float | None = None) -> np.ndarray:
    r = np.full(16, INF)
    r[list(FRONT)] = front
    if left is not None:
        r[[LEFT_FRONT, LEFT_REAR]] = left
    return r


def test_approach_stops_only_on_a_confirmed_wall():
    a = ApproachWall(0.6, confirm_steps=3)
    assert not a.update(POSE, _ring(0.3), 0.0).done  # a spike
    assert not a.update(POSE, _ring(), 0.05).done
    outs = [a.update(POSE, _ring(0.55), 0.1 + 0.05 * k).done for k in range(3)]
    assert outs == [False, False, True]
    # Without confirmation (the default) the first short reading stops it.
    assert ApproachWall(0.6).update(POSE, _ring(0.3), 0.0).done


def test_wall_follow_ignores_short_losses_of_the_side_echoes(robot):
    w = WallFollow("left", 0.45, 5.0, robot.sonar_xy, stop_at_corner=True, confirm_steps=4)
    for k in range(5):
        assert not w.update(POSE, _ring(left=0.40), 0.05 * k).done
    for k in range(3):  # both side echoes lost for three periods: still following
        assert not w.update(POSE, _ring(), 0.3 + 0.05 * k).done
    assert w.corners == []
    w.update(POSE, _ring(left=0.40), 0.5)
    outs = [w.update(POSE, _ring(), 0.55 + 0.05 * k).done for k in range(4)]
    assert outs == [False, False, False, True] and w.corners == ["convex"]


def test_echo_memory_with_two_hits_ignores_a_single_false_echo(robot):
    from navigation.memory import EchoMemory

    mem = EchoMemory((-2.0, 2.0, -2.0, 2.0), robot.sonar_xy, robot.sonar_yaw, min_hits=2)
    spike = np.full(16, INF)
    spike[3] = 0.3
    mem.add(POSE, spike, 0.0)
    mem.add(POSE, spike, 0.0)  # the same reading twice is still one reading
    assert not mem.occupied(0.1).any()
    mem.add(POSE, spike, 0.05)  # a second reading confirms it
    assert mem.occupied(0.1).any() and len(mem.points_near(POSE[:2], 1.0, 0.1)) > 0
    assert not EchoMemory((-2, 2, -2, 2), robot.sonar_xy, robot.sonar_yaw).occupied(0.0).any()


def test_an_escape_turn_the_body_does_not_follow_is_reversed_then_given_up():
    from navigation.navigator import _Escape

    dt, ranges = 0.05, np.full(16, np.inf)
    ranges[[0, 1, 2]] = 0.3  # the left is nearer: turn right
    esc = _Escape(ranges, back=False)
    pose = np.array([1.0, 1.0, 0.3])
    omegas = []
    for _ in range(200):  # blocked: the pose never moves
        o = esc.update(pose, ranges, 0.0, dt)
        if o.done:
            break
        omegas.append(o.omega)
    assert o.done and o.events and 2.0 <= len(omegas) * dt <= 2.2
    first, later = np.sign(omegas[: int(0.9 / dt)]), np.sign(omegas[int(1.1 / dt) :])
    assert np.all(first < 0) and np.all(later > 0)  # the other way after a second
    # A turn that moves finishes its quarter turn without a reversal.
    esc, th, steps = _Escape(ranges, back=False), 0.3, 0
    while not (o := esc.update(np.array([1.0, 1.0, th]), ranges, 0.0, dt)).done:
        assert o.omega < 0
        th += o.omega * dt
        steps += 1
    assert not o.events or o.events[0][0] == "scan_done"
    assert th == pytest.approx(0.3 - math.pi / 2, abs=0.05)
