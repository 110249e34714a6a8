"""A wall's direction from the parallel side sonars (``slam.wallpair``), and F0's corner
measured with them standing still (``Localizer``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import geometry as geo
from sim.sonar import SonarConfig, SonarModel
from slam.lines import Line
from slam.localizer import Localizer, LocalizerConfig, LocalizerOutput
from slam.wallpair import PairAverage, pair_wall, pairs_seeing, parallel_pairs

SONAR = SonarConfig(profile="coppeliasim", sigma_range_m=0.005)  # the default run's noise
TILT = math.radians(12.0)


def _mounts(robot):
    return np.ascontiguousarray(np.column_stack([robot.sonar_xy, robot.sonar_yaw]))


def _wall_in_base(pose, a_world, b_world, n_points=200):
    """The world segment a-b as a Line in the base frame of ``pose`` (r >= 0)."""
    a, b = geo.transform_points(geo.inverse(pose), np.array([a_world, b_world]))
    d = (b - a) / np.linalg.norm(b - a)
    n = np.array([-d[1], d[0]])
    if a @ n < 0:
        n = -n
    alpha = math.atan2(n[1], n[0])
    along = np.array([-n[1], n[0]])
    t = np.sort([a @ along, b @ along])
    return Line(alpha, float(a @ n), np.diag([1e-4, 1e-4]), n_points, float(t[0]), float(t[1]))


def test_the_p3dx_has_a_parallel_pair_on_each_side(robot):
    # US1/US16 on the left, US8/US9 on the right (0-based indices).
    assert parallel_pairs(robot.sonar_xy, robot.sonar_yaw) == [(0, 15), (7, 8)]


@pytest.mark.parametrize("tilt_deg", [-11.0, -4.0, 0.0, 2.5, 9.0])
def test_one_reading_of_a_pair_gives_the_walls_direction_and_distance(empty_room, robot, tilt_deg):
    """Exact cone readings of the north wall (y = 10) with the left pair, the robot turned
    off parallel: (alpha, r) in the base frame exactly; beyond the cone, or with one echo
    missing, none."""
    sonar = SonarModel(SONAR, empty_room.sonar)
    pose = np.array([5.0, 9.45, math.radians(tilt_deg)])
    d = sonar.exact_mounted(_mounts(robot), pose)
    xy, yaw = robot.sonar_xy, float(robot.sonar_yaw[0])
    wall = pair_wall(d[0], d[15], xy[0], xy[15], yaw, TILT)
    assert wall is not None
    assert abs(geo.wrap_angle(wall[0] - (math.pi / 2 - pose[2]))) < 1e-9
    assert abs(wall[1] - 0.55) < 1e-9
    assert pair_wall(d[0], math.inf, xy[0], xy[15], yaw, TILT) is None  # one echo only
    # Turned 20 deg the rear sensor sees the wall off its cone's edge: not a perpendicular.
    pose[2] = math.radians(20.0)
    d = sonar.exact_mounted(_mounts(robot), pose)
    assert pair_wall(d[0], d[15], xy[0], xy[15], yaw, TILT) is None


def test_the_average_of_a_pair_has_the_scatter_it_reports(empty_room, robot):
    """Sixty noisy readings standing still, 300 times: the mean's error has the standard
    deviation the average reports (within 15 %), about 1.9 deg / sqrt(60) at 5 mm; echoes off
    something nearer than the wall are gated out."""
    sonar = SonarModel(SONAR, empty_room.sonar)
    pose = np.array([5.0, 9.45, math.radians(3.0)])
    exact = sonar.exact_mounted(_mounts(robot), pose)
    wall = _wall_in_base(pose, (0.0, 10.0), (10.0, 10.0))
    bent = Line(wall.alpha + math.radians(1.5), wall.r, wall.cov, wall.n_points, wall.t0, wall.t1)
    pairs = pairs_seeing(
        bent,
        parallel_pairs(robot.sonar_xy, robot.sonar_yaw),
        robot.sonar_xy,
        robot.sonar_yaw,
        TILT,
        1.0,
    )
    assert pairs == [(0, 15)]
    rng = np.random.default_rng(3)
    errors, sigmas = [], []
    for _ in range(300):
        avg = PairAverage(bent, pairs, robot.sonar_xy, robot.sonar_yaw, TILT)
        for k in range(60):
            ranges = sonar.add_noise(exact, rng)
            if k % 10 == 0:
                ranges[15] = 0.2  # a chair leg in the rear sensor's cone
            avg.add(ranges)
        assert len(avg) == 54
        line = avg.line(20, 0.0, 0.0)
        errors.append(geo.wrap_angle(line.alpha - wall.alpha))
        sigmas.append(math.sqrt(line.cov[0, 0]))
    errors = np.asarray(errors)
    assert abs(errors.mean()) < 3 * errors.std() / math.sqrt(len(errors))  # unbiased
    assert errors.std() == pytest.approx(np.mean(sigmas), rel=0.15)
    assert math.radians(0.15) < errors.std() < math.radians(0.4)


def _corner_seen(robot, pose):
    """The localiser of a robot at ``pose`` in the empty room (F0 = world) that has just
    found the south-west corner in a bent buffer: the west wall (on its left) 1.5 deg off."""
    west = _wall_in_base(pose, (0.0, 0.0), (0.0, 3.0))
    south = _wall_in_base(pose, (0.0, 0.0), (2.5, 0.0))
    west = Line(west.alpha + math.radians(1.5), west.r, west.cov, 200, west.t0, west.t1)
    loc = Localizer(robot, LocalizerConfig(), sonar_range_m=1.0)
    out = LocalizerOutput(np.zeros(3), False, None, None)
    loc._look_for_f0([west, south], [1.0, 0.0], out)  # as _extract would call it
    return loc, out


def test_f0_is_measured_standing_still_and_a_move_starts_again(empty_room, robot):
    sonar = SonarModel(SONAR, empty_room.sonar)
    pose = np.array([0.6, 1.5, math.pi / 2 + math.radians(2.0)])  # facing north
    loc, out = _corner_seen(robot, pose)
    assert out.settling and out.corner is None and not loc.f0_known
    assert "y-axis wall with sonars 1/16" in out.events[0][1]
    rng = np.random.default_rng(11)
    exact = sonar.exact_mounted(_mounts(robot), pose)
    wheels = np.zeros(2)
    n = 0
    for k in range(200):
        if k == 30:  # nudged: the readings so far were taken elsewhere
            wheels = wheels + 0.01
        out = loc.step(wheels, sonar.add_noise(exact, rng))
        n += 1
        if not out.settling:
            break
    assert n == 31 + LocalizerConfig().f0_settle_readings  # 60 still readings after it
    assert out.corner is not None and loc.f0_known
    assert "standing still 60 readings" in out.events[-1][1]
    est = out.corner.robot_in_f0  # F0 = world in this room
    assert math.degrees(abs(geo.wrap_angle(float(est[2] - pose[2])))) < 0.5  # 1.5 before
    assert abs(est[0] - pose[0]) < 0.01  # across the measured wall
    assert abs(est[1] - pose[1]) < 0.02  # the nudge's 1 mm of odometry


def test_without_a_pair_on_the_walls_the_corner_is_taken_as_found(robot):
    pose = np.array([1.6, 1.5, math.pi / 4])  # both walls beyond the side sonars' reach
    loc, out = _corner_seen(robot, pose)
    assert not out.settling and out.corner is not None and loc.f0_known
