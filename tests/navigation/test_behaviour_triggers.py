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
    esc = _Escape(ranges, back=False, free_deg=None)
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
    esc, th, steps = _Escape(ranges, back=False, free_deg=None), 0.3, 0
    while not (o := esc.update(np.array([1.0, 1.0, th]), ranges, 0.0, dt)).done:
        assert o.omega < 0
        th += o.omega * dt
        steps += 1
    assert not o.events or o.events[0][0] == "scan_done"
    assert th == pytest.approx(0.3 - math.pi / 2, abs=0.05)


def test_an_escape_turns_the_way_its_body_clears_the_remembered_echoes(robot):
    """Seed 4's case (EKF driving): a door leaf 0.19 m beside the right rear sonar, the left
    free. The freer side is the left, but turning left swings the rear into the leaf."""
    from navigation.navigator import _Escape, turn_contact_deg

    leaf = np.column_stack([np.linspace(-0.45, 0.0, 10), np.full(10, -0.33)])
    fp, ax = robot.footprint_m, robot.axle_offset_m
    ccw, cw = turn_contact_deg(leaf, fp, ax, 1), turn_contact_deg(leaf, fp, ax, -1)
    assert ccw < 30.0 and cw > 45.0  # the front-right corner meets it only later
    # A point a turn never reaches, and none at all, block neither way.
    assert turn_contact_deg(np.array([[0.0, 0.6]]), fp, ax, 1) == math.inf
    assert turn_contact_deg(np.zeros((0, 2)), fp, ax, -1) == math.inf
    # The escape takes the way that clears, though the sonars' sums say the left is freer.
    ranges = np.full(16, np.inf)
    ranges[[8, 9]] = 0.19, 0.26
    assert _Escape(ranges, back=False, free_deg=None).turn.sign > 0
    assert _Escape(ranges, back=False, free_deg=(cw, ccw)).turn.sign < 0


def test_the_escape_leaves_out_echo_smear_inside_the_body(robot):
    """Tour seed 34 with the rotation shim: echoes stamped under an estimate 0.5 m off lay
    inside the body after the place fix and blocked both turns at the first 3 degrees, so
    the escape turned blind into the partition. Smear inside the footprint is left out; an
    echo beside the body still counts."""
    from navigation.navigator import NavigationConfig, Navigator, Task
    from navigation.posture import PostureConfig

    tasks = [Task("goal", "far", pose=np.array([8.0, 2.0, 0.0]))]
    nav = Navigator(tasks, robot, PostureConfig(), NavigationConfig(), (0, 10, 0, 10), 0.05)
    pose = np.array([5.0, 5.0, 0.0])
    mem = nav.memory
    nav._mem_pose = pose

    def stamp(x, y):
        col, row = np.floor((np.array([x, y]) - mem.origin) / mem.cell).astype(int)
        mem.stamp[row, col] = 1.0

    stamp(5.0, 5.0)
    stamp(5.05, 4.95)
    assert nav._turn_room(pose, 1.0) == (math.inf, math.inf)
    stamp(5.1, 5.0 - 0.5 * robot.footprint_m[1] - 0.04)  # a cell centred 1.75 cm beside
    cw, ccw = nav._turn_room(pose, 1.0)
    assert cw < 10.0 and ccw < 10.0


def test_a_dance_on_one_spot_counts_as_stuck_whatever_the_progress_measure(robot):
    """Tour seed 6: turning to and fro for 120 s in front of the foliage while the navigation
    function's value kept falling. Ten seconds within 0.1 m of one spot, away from the goal,
    start an escape; moving on, or turning at the goal itself, does not."""
    from navigation.navigator import NavigationConfig, Navigator, Task
    from navigation.posture import PostureConfig

    tasks = [Task("goal", "far", pose=np.array([8.0, 2.0, 0.0]))]
    cfg = NavigationConfig(stuck_s=10.0, stuck_radius_m=0.1)
    nav = Navigator(tasks, robot, PostureConfig(), cfg, (0, 10, 0, 10), 0.05)
    dt = 0.05
    for far, speed in ((2.0, 0.0), (2.0, 0.02), (0.3, 0.0)):
        nav._reset_progress(0.0)
        fired = []
        for k in range(int(14.0 / dt)):
            t = k * dt
            th = 0.6 * math.sin(t)  # turning to and fro
            pose = np.array([2.0 + speed * t + 0.03 * math.sin(3 * t), 2.0, th])
            if nav._dancing(pose, t, far):
                fired.append(t)
        if far > cfg.stuck_far_m and speed == 0.0:
            assert fired and 10.0 <= fired[0] < 10.0 + 2 * dt  # once the window is full
        else:
            assert not fired  # 2 cm/s leaves the 0.1 m circle; at the goal it never fires


def test_the_spot_track_keeps_its_window_as_it_grows():
    from navigation.navigator import _Track

    tr = _Track(capacity=8)
    for k in range(30):  # never read: it grows (8 -> 16 -> 32 rows)
        tr.append(0.1 * k, float(k), 0.0)
    assert len(tr.rows) == 32 and list(tr.rows[tr.start : tr.end, 1]) == list(range(30))
    tr.start = 28  # the test dropped the oldest; when full, the window moves to the front
    for k in range(30, 34):
        tr.append(0.1 * k, float(k), 0.0)
    assert len(tr.rows) == 32 and tr.start == 0
    assert list(tr.rows[tr.start : tr.end, 1]) == list(range(28, 34))
    tr.clear()
    assert tr.end == tr.start == 0
