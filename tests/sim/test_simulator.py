"""Simulator: exact arc integration, actuation, encoders, noise statistics, collisions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.compiled import compile_scene
from sim.scene import parse_scene
from sim.simulator import DriveConfig, SimConfig, Simulator, integrate_arc

IDEAL = SimConfig(drive=DriveConfig(latency_steps=0))


def _sim(scene, robot, cfg=IDEAL, seed=0, start=None):
    return Simulator(scene, robot, cfg, np.random.default_rng(seed), start_pose=start)


@given(
    ds=st.floats(-0.2, 0.2),
    dth=st.floats(-1.0, 1.0),
    th=st.floats(-math.pi, math.pi),
    offset=st.sampled_from([0.0, 0.0445]),
)
@settings(max_examples=200, deadline=None)
def test_arc_equals_many_small_steps(ds, dth, th, offset):
    start = np.array([1.0, -2.0, th])
    exact = integrate_arc(start, ds, dth, offset)
    # Midpoint integration of the axle unicycle over 20,000 sub-steps.
    n = 20_000
    mid = th + (np.arange(n) + 0.5) * dth / n
    h = th + dth
    ax = 1.0 + offset * math.cos(th) + ds / n * np.sum(np.cos(mid))
    ay = -2.0 + offset * math.sin(th) + ds / n * np.sum(np.sin(mid))
    small = np.array([ax - offset * math.cos(h), ay - offset * math.sin(h)])
    assert np.allclose(exact[:2], small, atol=1e-9)
    assert math.isclose(math.remainder(exact[2] - h, 2 * math.pi), 0.0, abs_tol=1e-12)


def test_turn_in_place_moves_the_reference_point_on_a_circle(empty_room, robot):
    sim = _sim(empty_room, robot, start=np.array([5.0, 5.0, 0.0]))
    for _ in range(40):
        frame = sim.step(np.array([-2.0, 2.0]))
    axle = frame.true_pose[:2] + 0.0445 * np.array(
        [math.cos(frame.true_pose[2]), math.sin(frame.true_pose[2])]
    )
    assert np.allclose(axle, [5.0445, 5.0], atol=1e-12)  # the axle stays put
    assert frame.true_pose[2] != 0.0


def test_straight_drive_and_encoders(empty_room, robot):
    sim = _sim(empty_room, robot, start=np.array([2.0, 5.0, 0.0]))
    for _ in range(20):
        frame = sim.step(np.array([5.0, 5.0]))
    assert np.allclose(frame.wheel_angles, [5.0, 5.0])  # 20 x 0.05 s x 5 rad/s
    assert frame.true_pose[0] == pytest.approx(2.0 + 5.0 * 0.0975, abs=1e-12)
    assert frame.t == pytest.approx(1.0)


def test_wheel_limit_and_latency(empty_room, robot):
    sim = _sim(
        empty_room,
        robot,
        SimConfig(drive=DriveConfig(latency_steps=1)),
        start=np.array([2.0, 5.0, 0.0]),
    )
    first = sim.step(np.array([30.0, -30.0]))
    assert np.allclose(first.wheel_angles, 0.0)  # the request acts one period later
    second = sim.step(np.array([0.0, 0.0]))
    assert np.allclose(second.wheel_angles, [12.0 * 0.05, -12.0 * 0.05])  # clipped to 12 rad/s


def test_acceleration_limit(empty_room, robot):
    cfg = SimConfig(drive=DriveConfig(latency_steps=0, max_wheel_accel_rad_s2=20.0))
    sim = _sim(empty_room, robot, cfg, start=np.array([2.0, 5.0, 0.0]))
    speeds = []
    for _ in range(10):
        sim.step(np.array([10.0, 10.0]))
        speeds.append(sim.wheel_speed[0])
    assert np.allclose(np.diff(speeds[:10]), 1.0) or speeds[-1] == 10.0
    assert speeds[0] == pytest.approx(1.0)


def test_encoder_quantisation(empty_room, robot):
    cfg = SimConfig(drive=DriveConfig(latency_steps=0, encoder_ticks_per_rev=19150))
    sim = _sim(empty_room, robot, cfg, start=np.array([2.0, 5.0, 0.0]))
    frame = sim.step(np.array([1.2345, 1.0]))
    q = 2 * math.pi / 19150
    assert np.allclose(frame.wheel_angles / q, np.round(frame.wheel_angles / q))
    assert abs(frame.wheel_angles[0] - 1.2345 * 0.05) < q


def test_slip_noise_grows_with_the_square_root_of_distance(empty_room, robot):
    k = 0.01
    cfg = SimConfig(drive=DriveConfig(latency_steps=0, slip_sigma_m_per_sqrt_m=k))
    # One period at 10 rad/s rolls 0.04875 m per wheel; the heading error of one step is
    # (e_r - e_l) / L, so its std is sqrt(2) k sqrt(ds) / L.
    ds = 10.0 * 0.05 * robot.wheel_radius_m
    sim = _sim(empty_room, robot, cfg, start=np.array([5.0, 5.0, 0.0]))
    errors = []
    for _ in range(4000):
        sim.reset()
        errors.append(sim.step(np.array([10.0, 10.0])).true_pose[2])
    want = math.sqrt(2) * k * math.sqrt(ds) / robot.track_m
    assert np.std(errors) == pytest.approx(want, rel=0.05)


def test_systematic_errors_bend_the_path(empty_room, robot):
    cfg = SimConfig(drive=DriveConfig(latency_steps=0, wheel_radius_error_right=0.01))
    sim = _sim(empty_room, robot, cfg, start=np.array([2.0, 5.0, 0.0]))
    for _ in range(20):
        frame = sim.step(np.array([5.0, 5.0]))
    # Right wheel 1 % larger: the robot turns left by 0.01 r phi / L.
    assert frame.true_pose[2] == pytest.approx(0.01 * 0.0975 * 5.0 / 0.331, rel=1e-9)
    assert np.allclose(frame.wheel_angles, [5.0, 5.0])  # encoders see the wheel, not the ground


def test_same_seed_same_run(advrob, robot):
    cfg = SimConfig(drive=DriveConfig(slip_sigma_m_per_sqrt_m=0.01))
    runs = []
    for _ in range(2):
        sim = _sim(advrob, robot, cfg, seed=7)
        runs.append([sim.step(np.array([3.0, 3.5])).sonar_ranges for _ in range(50)])
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))


def test_box_in_the_path_is_hit_and_a_free_path_is_not(scene_dict, robot):
    box = {"name": "box", "shape": "rect", "rect": [4.0, 4.6, 4.7, 5.3]}
    scene = compile_scene(parse_scene(scene_dict(obstacles=[box])), robot)
    sim = _sim(scene, robot, start=np.array([2.0, 5.0, 0.0]))
    hit_at = None
    for k in range(200):
        frame = sim.step(np.array([6.0, 6.0]))
        if frame.collided:
            hit_at = k
            break
    assert hit_at is not None and frame.contacts == ("box",)
    # Stopped just before the box: front of the footprint within one step of x = 4.0.
    front = frame.true_pose[0] + 0.2595
    assert 4.0 - 6.0 * 0.0975 * 0.05 - 1e-9 <= front < 4.0
    assert sim.collisions == 1
    for _ in range(5):  # pushing on: still one contact event, the robot does not move
        again = sim.step(np.array([6.0, 6.0]))
    assert sim.collisions == 1 and np.allclose(again.true_pose, frame.true_pose)
    # A parallel path 0.6 m to the side is free.
    sim = _sim(scene, robot, start=np.array([2.0, 5.9, 0.0]))
    assert not any(sim.step(np.array([6.0, 6.0])).collided for _ in range(200))
    assert sim.collisions == 0 and sim.pose[0] > 7.0


def test_sonar_sees_the_wall_ahead(empty_room, robot):
    sim = _sim(empty_room, robot, start=np.array([9.5, 5.0, 0.0]))
    frame = sim.reset()
    # US4 and US5 (+/-10 deg) face the east wall (x = 10) from x = 9.5 + 0.2092.
    d = 10.0 - (9.5 + 0.2092)
    assert frame.sonar_ranges[3] == pytest.approx(d, abs=1e-9)
    assert frame.sonar_ranges[4] == pytest.approx(d, abs=1e-9)
    assert np.all(np.isinf(frame.sonar_ranges[8:]))  # nothing behind within 1 m


def test_bad_wheel_command_is_refused(empty_room, robot):
    sim = _sim(empty_room, robot)
    with pytest.raises(ValueError, match="2 finite numbers"):
        sim.step(np.array([np.nan, 1.0]))
