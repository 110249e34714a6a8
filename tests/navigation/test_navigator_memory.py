"""The echo memory in the odometry frame follows the robot through a correction of the
estimate; in the pose's frame it stays where the old estimate put it, unless the correction
is a jump, which clears it. Arc trimming."""

from __future__ import annotations

import numpy as np
import pytest

from navigation.navigator import NavigationConfig, Navigator, Task
from navigation.posture import PostureConfig


@pytest.mark.parametrize("frame", ["odometry", "pose"])
def test_remembered_echoes_follow_a_corrected_estimate_in_the_odometry_frame(robot, frame):
    tasks = [Task("goal", "far", pose=np.array([8.0, 2.0, 0.0]))]
    # Without the forgetting of a jump (tested below), which would clear the memory here.
    cfg = NavigationConfig(memory_frame=frame, memory_forget_jump_m=0.0)
    nav = Navigator(tasks, robot, PostureConfig(), cfg, (0, 10, 0, 10), 0.05)
    ranges = np.full(robot.n_sonars, np.inf)
    ranges[[3, 4]] = 0.5  # the two front sonars: something 0.5 m ahead
    odom = np.array([2.0, 2.0, 0.0])
    nav.update(odom.copy(), ranges, 0.0, odom)
    before = nav.memory_points(0.0)
    # The filter corrects the estimate by 0.3 m; the robot has not moved, nor has dead
    # reckoning.
    nav.update(np.array([2.3, 2.0, 0.0]), np.full(robot.n_sonars, np.inf), 0.05, odom)
    after = nav.memory_points(0.05)
    assert len(before) > 0 and len(after) == len(before)
    shift = after.mean(axis=0) - before.mean(axis=0)
    want = [0.3, 0.0] if frame == "odometry" else [0.0, 0.0]
    np.testing.assert_allclose(shift, want, atol=1e-9)


@pytest.mark.parametrize("jump", [0.1, 0.3])
def test_the_memory_forgets_its_echoes_when_the_pose_jumps_against_the_odometry(robot, jump):
    """With ``memory_forget_jump_m`` 0.2 a correction of 0.3 m (a place fix) clears what the
    memory holds, which sits where the old estimate put it; one of 0.1 m leaves it, and so
    does a move the odometry explains (its frame is another one: rotated and shifted)."""
    tasks = [Task("goal", "far", pose=np.array([8.0, 2.0, 0.0]))]
    cfg = NavigationConfig(memory_forget_jump_m=0.2)
    nav = Navigator(tasks, robot, PostureConfig(), cfg, (0, 10, 0, 10), 0.05)
    echo, none = np.full(robot.n_sonars, np.inf), np.full(robot.n_sonars, np.inf)
    echo[[3, 4]] = 0.5
    odom = np.array([5.0, 5.0, 1.0])
    nav.update(np.array([2.0, 2.0, 0.0]), echo, 0.0, odom)
    held = len(nav.memory_points(0.0))
    odom = odom + np.array([0.4 * np.cos(1.0), 0.4 * np.sin(1.0), 0.0])  # as the pose moved
    nav.update(np.array([2.4, 2.0, 0.0]), none, 0.05, odom)
    assert held > 0 and len(nav.memory_points(0.05)) == held
    nav.update(np.array([2.4 + jump, 2.0, 0.0]), none, 0.1, odom)  # the filter's correction
    assert len(nav.memory_points(0.1)) == (held if jump < 0.2 else 0)


@pytest.mark.parametrize("jump", [0.04, 0.2])
def test_a_jump_past_the_goal_has_the_robot_back_up_to_it(robot, jump):
    """With ``posture_restart_jump_m`` 0.05 a correction of 0.2 m that puts the goal behind
    the robot has the posture controller back up to it; one of 4 cm keeps its direction,
    and so does a move the odometry explains."""
    tasks = [Task("goal", "g", pose=np.array([5.0, 2.0, 0.0]))]
    cfg = NavigationConfig(posture_restart_jump_m=0.05, avoider="none")
    posture = PostureConfig(reverse_max_m=1.0)
    nav = Navigator(tasks, robot, posture, cfg, (0, 10, 0, 10), 0.05)
    none = np.full(robot.n_sonars, np.inf)
    assert nav.update(np.array([4.9, 2.0, 0.0]), none, 0.0, np.array([1.0, 1.0, 0.0])).v > 0
    odom = np.array([1.08, 1.0, 0.0])  # the robot drove 8 cm, as the pose says
    assert nav.update(np.array([4.98, 2.0, 0.0]), none, 0.05, odom).v > 0
    cmd = nav.update(np.array([4.98 + jump, 2.0, 0.0]), none, 0.1, odom)  # the goal behind
    assert (cmd.v < 0) == (jump > 0.05)


def _stamped_samples(robot, ranges, trim_deg):
    """Which of the five arc samples of US2 (index 1) the memory stamped."""
    from navigation.memory import EchoMemory

    mem = EchoMemory((0, 4, 0, 4), robot.sonar_xy, robot.sonar_yaw, trim_cone_deg=trim_deg)
    pose = np.array([2.0, 2.0, 0.0])
    mem.add(pose, ranges, 1.0)
    out = []
    for a in mem._arc:
        ang = robot.sonar_yaw[1] + a
        q = pose[:2] + robot.sonar_xy[1] + ranges[1] * np.array([np.cos(ang), np.sin(ang)])
        row, col = np.floor((q[::-1] - mem.origin[::-1]) / mem.cell).astype(int)
        out.append(bool(mem.stamp[row, col] == 1.0))
    return out


def test_an_arc_is_trimmed_where_another_sonar_sees_through(robot):
    """US2 (50 deg) echoes at 0.6 m. US3 (30 deg), whose cone holds the arc's sample at
    38 deg (44 deg is outside it, seen from US3), hears nothing within its reach: the echo is
    not there. When US3 echoes at the same range, the whole arc stays; without trimming it
    always does."""
    ranges = np.full(robot.n_sonars, np.inf)
    ranges[1] = 0.6
    assert _stamped_samples(robot, ranges, 0.0) == [True] * 5
    assert _stamped_samples(robot, ranges, 15.0) == [False, True, True, True, True]
    ranges[2] = 0.6
    assert _stamped_samples(robot, ranges, 15.0) == [True] * 5
    ranges[2] = 0.9  # US3 sees beyond the samples in its cone
    assert _stamped_samples(robot, ranges, 15.0) == [False, True, True, True, True]


def test_an_arc_trimmed_away_whole_is_stamped_whole(robot):
    """Cones wide enough to cover the whole arc leave no sample: the echo came from somewhere,
    so the arc is stamped untrimmed."""
    ranges = np.full(robot.n_sonars, np.inf)
    ranges[1] = 0.6
    assert _stamped_samples(robot, ranges, 40.0) == [True] * 5


@pytest.mark.parametrize("lost", [False, True])
def test_a_lost_robot_waits_in_front_of_a_doorway_before_it_crosses(robot, lost):
    """Aligned in front of a doorway while the localiser says it is lost, the door step
    stands ``door_lost_wait_s`` (the lost fixes going on), then crosses; not lost, it crosses
    at once."""
    from navigation.navigator import Doorway

    opening = np.array([[5.0, 3.0], [5.8, 3.0]])
    tasks = [Task("door", "d", door=Doorway("d", opening, 0.15))]
    cfg = NavigationConfig(door_lost_wait_s=2.0, avoider="none")
    nav = Navigator(tasks, robot, PostureConfig(), cfg, (0, 10, 0, 10), 0.05)
    none, cov = np.full(robot.n_sonars, np.inf), np.eye(3) * 1e-4
    staging = np.array([5.4, 3.0 - cfg.door_staging_m, np.pi / 2])
    modes = []
    for k in range(60):  # 3 s standing at the staging pose
        cmd = nav.update(staging, none, 0.05 * k, staging, cov, lost)
        modes.append(cmd.mode)
    waited = modes.count("door_wait")
    assert waited == (40 if lost else 0)  # 2 s of 0.05 s periods
    assert modes[-1] == "door"  # crossing


@pytest.mark.parametrize("lost", [False, True])
def test_a_crossing_blocked_while_lost_waits_again_then_gives_up(robot, lost):
    """A doorway drawn on a solid wall: every crossing sees the wall ahead and backs off. Not
    lost, the door step tries ``door_retries`` more times and gives up; lost, the next attempt
    would repeat the estimate's error, so it waits again once aligned and gives up if still
    lost then, having pushed at the wall once."""
    from navigation.navigator import Doorway
    from sim.simulator import integrate_arc

    wall_y = 3.0 - 0.075  # the near face of a 0.15 m wall whose centre line is y = 3
    tasks = [Task("door", "d", door=Doorway("d", np.array([[5.0, 3.0], [5.8, 3.0]]), 0.15))]
    cfg = NavigationConfig(door_lost_wait_s=1.0, avoider="none")
    nav = Navigator(tasks, robot, PostureConfig(), cfg, (0, 10, 0, 10), 0.05)
    cov = np.eye(3) * 1e-4
    pose = np.array([5.4, 3.0 - cfg.door_staging_m, np.pi / 2])
    texts = []
    for k in range(1200):  # 60 s
        ranges = np.full(robot.n_sonars, np.inf)
        for i in (3, 4):  # the front sonars see the wall ahead
            c, s = np.cos(pose[2]), np.sin(pose[2])
            sy = pose[1] + s * robot.sonar_xy[i, 0] + c * robot.sonar_xy[i, 1]
            d = (wall_y - sy) / np.sin(pose[2] + robot.sonar_yaw[i])
            ranges[i] = d if 0 < d < 1.0 else np.inf
        cmd = nav.update(pose.copy(), ranges, 0.05 * k, pose.copy(), cov, lost)
        texts += [e.text for e in cmd.events]
        if nav.done:
            break
        v, w = cmd.v, cmd.omega
        pose = integrate_arc(pose, v * 0.05, w * 0.05, robot.axle_offset_m)
    assert nav.outcomes[0].status == "failed"
    end = next(x for x in texts if "given up" in x)
    blocked = [x for x in texts if "backing off" in x]
    waits = [x for x in texts if "waiting" in x]
    if lost:
        assert len(blocked) == 1 and len(waits) == 2, texts
        assert end.endswith("still lost after a crossing blocked while lost"), end
    else:
        assert len(blocked) == cfg.door_retries and not waits, texts
        assert end.endswith(f"({cfg.door_retries + 1} attempts)"), end
