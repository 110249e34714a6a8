"""The door passage measures the robot's position with the side sonars (no pose used)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navigation.behaviours import DoorPass
from sim.sonar import SonarConfig, SonarModel


@pytest.mark.parametrize("door", ["left_door", "right_door"])
@pytest.mark.parametrize("offset", [-0.05, 0.0, 0.04])
@pytest.mark.parametrize("inwards", [True, False])
def test_a_crossing_gives_one_fix_at_the_true_position(advrob, robot, door, offset, inwards):
    """Drive straight through the doorway (world frame, exact sonar of the CoppeliaSim
    profile): the open leaf on the main-room side, both directions, off the centre line."""
    sonar = SonarModel(SonarConfig(profile="coppeliasim"), advrob.sonar)
    d = advrob.scene.doorway(door)
    opening = np.asarray(d.opening, dtype=float)
    centre = opening.mean(axis=0)
    heading = math.pi / 2 if inwards else -math.pi / 2  # north: into the office
    start = centre + np.array([offset, -1.0 if inwards else 1.0])
    behaviour = DoorPass(opening, d.depth, np.array([*start, heading]), sonar_xy=robot.sonar_xy)
    fixes = []
    for s in np.arange(0.0, 2.0, 0.0125):  # 0.25 m/s at 20 Hz
        pose = np.array([start[0], start[1] + (s if inwards else -s), heading])
        fix = behaviour.fix(sonar.exact(robot.sonar_xy, robot.sonar_yaw, body_pose=pose))
        if fix is not None:
            fixes.append((pose, *fix))
    assert len(fixes) == 1
    pose, xy, cov = fixes[0]
    err = xy - pose[:2]
    assert abs(err[0]) < 0.005  # across the door: to the millimetre without noise
    sigma_along = math.sqrt(cov[1, 1])
    assert abs(err[1]) < 2.0 * sigma_along  # along it: within the stated spread
    assert 0.05 < sigma_along < 0.09
    # The fix is taken between the posts.
    assert abs(pose[1] - centre[1]) < d.depth / 2 + 0.2
