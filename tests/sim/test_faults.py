"""Injected faults: each does what sim/faults.py says, and none draws when it is off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.faults import FaultConfig
from sim.simulator import DriveConfig, SimConfig, Simulator

BASE = SimConfig(drive=DriveConfig(latency_steps=0))


def _sim(scene, robot, faults: FaultConfig, seed: int = 0, sonar=None) -> Simulator:
    cfg = BASE.model_copy(update={"faults": faults, **({"sonar": sonar} if sonar else {})})
    return Simulator(scene, robot, cfg, np.random.default_rng(seed))


def _drive(sim: Simulator, n: int, cmd=(4.0, 4.0)):
    sim.reset()
    return [sim.step(np.array(cmd, dtype=float)) for _ in range(n)]


def test_faults_that_are_off_draw_nothing(small_room, robot):
    """A run with only deterministic faults (none due yet) matches a run without faults."""
    noisy = BASE.sonar.model_copy(update={"sigma_range_m": 0.01, "dropout_prob": 0.1})
    plain = _drive(_sim(small_room, robot, FaultConfig(), sonar=noisy), 100)
    late = FaultConfig(kidnaps=[{"t_s": 99.0}], slip_bursts=[{"t_s": 99.0}])
    other = _drive(_sim(small_room, robot, late, sonar=noisy), 100)
    for a, b in zip(plain, other, strict=True):
        np.testing.assert_array_equal(a.sonar_ranges, b.sonar_ranges)
        np.testing.assert_array_equal(a.true_pose, b.true_pose)


def test_spurious_echoes_are_short_and_as_frequent_as_asked(small_room, robot):
    frames = _drive(_sim(small_room, robot, FaultConfig(spurious_prob=0.05)), 2000, (0.0, 0.0))
    clean = _drive(_sim(small_room, robot, FaultConfig()), 1, (0.0, 0.0))[0].sonar_ranges
    ranges = np.array([f.sonar_ranges for f in frames])
    changed = ranges != clean[None]
    assert changed.mean() == pytest.approx(0.05, abs=0.005)
    assert (ranges[changed] >= 0.05).all() and (ranges[changed] <= 0.5).all()


def test_crosstalk_reports_a_neighbours_range(small_room, robot):
    frames = _drive(_sim(small_room, robot, FaultConfig(crosstalk_prob=0.2)), 500, (0.0, 0.0))
    clean = _drive(_sim(small_room, robot, FaultConfig()), 1, (0.0, 0.0))[0].sonar_ranges
    n_changed = 0
    for f in frames:
        for k in np.nonzero(f.sonar_ranges != clean)[0]:
            half = range(0, 8) if k < 8 else range(8, 16)
            neighbours = [clean[j] for j in (k - 1, k + 1) if j in half]
            assert f.sonar_ranges[k] in neighbours
            n_changed += 1
    assert n_changed > 100


def test_slip_burst_moves_the_wheels_more_or_less_than_the_encoders_say(empty_room, robot):
    burst = FaultConfig(slip_bursts=[{"t_s": 0.0, "duration_s": 2.0, "left": 0.1, "right": -0.1}])
    frames = _drive(_sim(empty_room, robot, burst), 40)  # exactly the 2 s of the burst
    ideal = _drive(_sim(empty_room, robot, FaultConfig()), 40)
    np.testing.assert_allclose(frames[-1].wheel_angles, ideal[-1].wheel_angles)
    # Left rolls 1.1x, right 0.9x: the robot turns right by (0.9 - 1.1) d / track.
    d = 4.0 * 2.0 * robot.wheel_radius_m
    turn = frames[-1].true_pose[2] - ideal[-1].true_pose[2]
    assert turn == pytest.approx(-0.2 * d / robot.track_m, rel=1e-6)


def test_encoder_glitch_offsets_one_count_from_then_on(empty_room, robot):
    glitch = FaultConfig(encoder_glitches=[{"t_s": 1.0, "wheel": "right", "jump_rad": 0.7}])
    frames = _drive(_sim(empty_room, robot, glitch), 40)
    ideal = _drive(_sim(empty_room, robot, FaultConfig()), 40)
    for f, g in zip(frames, ideal, strict=True):
        jump = 0.7 if f.t >= 1.0 - 1e-9 else 0.0
        np.testing.assert_allclose(f.wheel_angles - g.wheel_angles, [0.0, jump], atol=1e-12)
        np.testing.assert_array_equal(f.true_pose, g.true_pose)


def test_kidnapping_moves_the_robot_without_turning_the_wheels(small_room, robot):
    kid = FaultConfig(kidnaps=[{"t_s": 1.0, "distance_m": 0.5, "turn_deg": 20.0}])
    sim = _sim(small_room, robot, kid)
    frames = _drive(sim, 40, (0.0, 0.0))
    before, after = frames[18], frames[19]  # t = 0.95 s, then 1.0 s
    assert after.t == pytest.approx(1.0)
    moved = np.hypot(*(after.true_pose[:2] - before.true_pose[:2]))
    assert moved == pytest.approx(0.5)
    assert math.degrees(after.true_pose[2] - before.true_pose[2]) == pytest.approx(20.0)
    np.testing.assert_array_equal(after.wheel_angles, before.wheel_angles)
    assert sim.fault_events and "kidnapped 0.50 m" in sim.fault_events[0][1]
    assert not any(f.collided for f in frames)


def test_kidnapping_towards_a_wall_picks_a_free_direction(small_room, robot):
    # Facing the south wall from 0.4 m: straight ahead would put the robot into it.
    start = np.array([3.0, 0.45, -math.pi / 2])
    cfg = BASE.model_copy(
        update={"faults": FaultConfig(kidnaps=[{"t_s": 0.05, "distance_m": 0.5}])}
    )
    sim = Simulator(small_room, robot, cfg, np.random.default_rng(0), start_pose=start)
    sim.reset()
    f = sim.step(np.zeros(2))
    assert np.hypot(*(f.true_pose[:2] - start[:2])) == pytest.approx(0.5)
    assert not small_room.footprint_contacts(f.true_pose, robot, inside_check=True)
