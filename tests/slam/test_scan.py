"""Sonar points in the base frame and the odometry-registered scan buffer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.simulator import DriveConfig, SimConfig, Simulator
from slam.odometry import Odometry, OdometryConfig
from slam.scan import ScanBuffer, ScanConfig, sonar_points


def test_point_on_the_beam_axis_with_cone_uncertainty(robot):
    ranges = np.full(16, np.inf)
    ranges[3] = 0.8
    pts, cov, idx = sonar_points(ranges, robot.sonar_xy, robot.sonar_yaw, 0.01, 30.0)
    assert list(idx) == [3]
    yaw = math.radians(10)
    assert pts[0] == pytest.approx(
        robot.sonar_xy[3] + 0.8 * np.array([math.cos(yaw), math.sin(yaw)])
    )
    along = np.array([math.cos(yaw), math.sin(yaw)])
    across = np.array([-math.sin(yaw), math.cos(yaw)])
    assert along @ cov[0] @ along == pytest.approx(0.01**2)
    assert across @ cov[0] @ across == pytest.approx((0.8 * math.radians(30) / math.sqrt(12)) ** 2)


def test_buffer_registers_points_by_odometry_and_forgets_by_distance(small_room, robot):
    sim = Simulator(
        small_room,
        robot,
        SimConfig(drive=DriveConfig(latency_steps=0)),
        np.random.default_rng(0),
        start_pose=np.array([1.0, 0.8, 0.0]),
    )
    frame = sim.reset()
    odo = Odometry(robot, OdometryConfig(), frame.true_pose)
    odo.update(frame.wheel_angles)
    buf = ScanBuffer(ScanConfig(length_m=1.0), robot.sonar_xy, robot.sonar_yaw)
    for _ in range(60):  # 60 x 5 cm x ... drive east along the south wall
        frame = sim.step(np.array([5.0, 5.0]))
        odo.update(frame.wheel_angles)
        buf.add(odo.pose, odo.cov, frame.sonar_ranges)
    bp = buf.points(odo.pose, odo.cov)
    pts, cov, order = bp.pts, bp.cov, bp.order
    # Noise-free drive: the right side sonars (US8, US9 at -90 deg) see the south wall (y = 0)
    # at normal incidence, so their axis points map onto it exactly.
    world = frame.true_pose
    c, s = math.cos(world[2]), math.sin(world[2])
    wy = world[1] + s * pts[:, 0] + c * pts[:, 1]
    side = np.isin(bp.sonar, [7, 8])
    assert side.sum() > 20 and np.allclose(wy[side], 0.0, atol=1e-6)
    # Only about the last metre of travel is kept (60 steps of 2.4 cm = 1.46 m driven).
    assert order.max() - order.min() + 1 <= 1.0 / (5.0 * 0.0975 * 0.05) + 2
    # Older points carry more odometry drift.
    first, last = order == order.min(), order == order.max()
    assert np.trace(cov[first][0]) >= np.trace(cov[last][0]) - 1e-12


def test_points_know_their_age_and_a_clear_can_keep_the_newest(robot):
    buf = ScanBuffer(ScanConfig(), robot.sonar_xy, robot.sonar_yaw)
    ranges = np.full(16, np.inf)
    ranges[3] = 0.5
    none = np.full(16, np.inf)
    pose, cov = np.zeros(3), np.zeros((3, 3))
    for k in range(10):  # a return at readings 0, 2, 4, 6, 8; nothing at the odd ones
        buf.add(pose, cov, ranges if k % 2 == 0 else none)
    bp = buf.points(pose, cov)
    assert sorted(bp.age.tolist()) == [1, 3, 5, 7, 9]
    buf.clear(keep_readings=4)  # the readings 6..9 stay: the returns of 6 and 8
    assert len(buf) == 2
    assert sorted(buf.points(pose, cov).age.tolist()) == [1, 3]
    buf.clear()
    assert len(buf) == 0 and len(buf.points(pose, cov).age) == 0


def test_the_incremental_stack_is_the_stack_of_every_entry(robot):
    # Readings come and go (travel, the point cap, clears that keep the newest readings):
    # the buffer's points, built from the previous call's stack, equal those built afresh.
    rng = np.random.default_rng(4)
    buf = ScanBuffer(ScanConfig(length_m=1.0, max_points=300), robot.sonar_xy, robot.sonar_yaw)
    pose, checked = np.zeros(3), 0
    for k in range(400):
        pose = pose + np.array([0.02 * math.cos(pose[2]), 0.02 * math.sin(pose[2]), 0.01])
        ranges = rng.uniform(0.1, 1.0, 16)
        ranges[rng.random(16) < 0.5] = np.inf
        if k % 50 == 7:
            ranges[:] = np.inf  # a reading without echoes adds no entry
        buf.add(pose, np.eye(3) * 1e-4 * k, ranges)
        if k % 97 == 96:
            buf.clear(keep_readings=int(rng.integers(0, 20)))
        if k % 3 and len(buf):
            got = buf.points(pose, np.eye(3) * 1e-4 * (k + 1))
            buf._stacked = None
            want = buf.points(pose, np.eye(3) * 1e-4 * (k + 1))
            for name in want.__dataclass_fields__:
                assert np.array_equal(getattr(got, name), getattr(want, name)), (k, name)
            checked += 1
    assert checked > 200


def test_tracking_limits_drop_the_older_points_at_once_and_from_then_on(robot):
    # A turn in place: one return per reading, 0.1 rad apart. While F0 is sought the buffer
    # keeps 2 pi + 0.5 of turning; tracking, here, a quarter turn.
    cfg = ScanConfig(track_length_m=1.5, track_turn_rad=math.pi / 2)
    buf = ScanBuffer(cfg, robot.sonar_xy, robot.sonar_yaw)
    ranges = np.full(16, np.inf)
    ranges[3] = 0.5
    cov = np.zeros((3, 3))
    for k in range(80):  # 7.9 rad turned
        buf.add(np.array([0.0, 0.0, 0.1 * k]), cov, ranges)
    assert len(buf) == 68  # the readings of the last 6.78 rad: 6.7 of them apart, and now
    buf.track()
    assert len(buf) == 16  # those of the last pi / 2: 1.5 rad apart
    for k in range(80, 120):
        buf.add(np.array([0.0, 0.0, 0.1 * k]), cov, ranges)
    assert len(buf) == 16
    ages = buf.points(np.array([0.0, 0.0, 11.9]), cov).age
    assert sorted(ages.tolist()) == list(range(16))
    # Tracking without its own limits keeps the limits of the search.
    same = ScanBuffer(
        ScanConfig(track_length_m=None, track_turn_rad=None), robot.sonar_xy, robot.sonar_yaw
    )
    for k in range(80):
        same.add(np.array([0.0, 0.0, 0.1 * k]), cov, ranges)
    same.track()
    assert len(same) == 68
