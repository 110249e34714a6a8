"""The echo memory in the odometry frame follows the robot through a correction of the
estimate; in the pose's frame it stays where the old estimate put it."""

from __future__ import annotations

import numpy as np
import pytest

from navigation.navigator import NavigationConfig, Navigator, Task
from navigation.posture import PostureConfig


@pytest.mark.parametrize("frame", ["odometry", "pose"])
def test_remembered_echoes_follow_a_corrected_estimate_in_the_odometry_frame(robot, frame):
    tasks = [Task("goal", "far", pose=np.array([8.0, 2.0, 0.0]))]
    nav = Navigator(
        tasks, robot, PostureConfig(), NavigationConfig(memory_frame=frame), (0, 10, 0, 10), 0.05
    )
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
