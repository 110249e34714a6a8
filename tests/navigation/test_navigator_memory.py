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
